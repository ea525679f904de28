"""The nine commands share one vocabulary: the same flag means the same thing, one overwrite rule
(refuse unless --force; collect appends), and a clean stop with exit 130 on SIGTERM."""

import json
import signal
import subprocess
import sys
import time

import pytest

COMMANDS = {
    "bilateral-collect": "bilateral.collect",
    "bilateral-replay": "bilateral.replay",
    "bilateral-train": "learning.train",
    "bilateral-run": "learning.autonomous",
    "bilateral-eval": "learning.evaluate",
    "bilateral-select": "learning.selection",
    "bilateral-attribution": "learning.attribution",
    "bilateral-export": "learning.export",
    "bilateral-view": "bilateral.view",
}
FORCE = ["bilateral-replay", "bilateral-train", "bilateral-run", "bilateral-eval",
         "bilateral-select", "bilateral-attribution", "bilateral-export",
         "bilateral-view"]  # fmt: skip
NO_PROGRESS = ["bilateral-collect", "bilateral-train", "bilateral-eval", "bilateral-select",
               "bilateral-attribution", "bilateral-export"]  # fmt: skip
VIDEO_PATH = ["bilateral-replay", "bilateral-run"]
RUN_OPTIONS = ["--interpolate", "--link", "--delay-ms", "--frame-loss", "--outage", "--watchdog-ms",
               "--max-age-ms"]  # fmt: skip


def _help(command: str) -> str:
    result = subprocess.run(
        [sys.executable, "-m", COMMANDS[command], "--help"],
        capture_output=True,
        text=True,
        env={"COLUMNS": "200", "PATH": ""},
    )
    assert result.returncode == 0, result.stderr
    return result.stdout


@pytest.fixture(scope="module")
def helps():
    return {c: _help(c) for c in COMMANDS}


def _has_option(text: str, flag: str) -> bool:
    return any(line.strip().split(" ")[0].rstrip(",") == flag for line in text.splitlines())


def _line(text: str, flag: str) -> str:
    return next(line for line in text.splitlines() if line.strip().startswith(flag))


def test_shared_flags_mean_the_same_everywhere(helps):
    for command in FORCE:
        assert "--force" in helps[command], command
        assert "overwrite" in _line(helps[command], "--force") or "start over" in _line(
            helps[command], "--force"
        )
    assert not _has_option(helps["bilateral-collect"], "--force")
    assert "appends by design" in " ".join(helps["bilateral-collect"].split())
    for command in NO_PROGRESS:
        assert _line(helps[command], "--no-progress").split(None, 1)[1] == "no progress bar"
    for command in VIDEO_PATH:
        assert _line(helps[command], "--video").split()[1] == "VIDEO"  # a path
    assert _has_option(helps["bilateral-collect"], "--videos")
    assert not _has_option(helps["bilateral-collect"], "--video")
    for command in ("bilateral-collect", "bilateral-train", "bilateral-eval",
                    "bilateral-attribution", "bilateral-export"):  # fmt: skip
        assert "--out OUT" in helps[command]
    for option in RUN_OPTIONS:  # evaluation runs what bilateral-run runs
        assert option in helps["bilateral-eval"] and option in helps["bilateral-run"], option


@pytest.fixture(scope="module")
def checkpoint(small_dataset, tmp_path_factory):
    out = tmp_path_factory.mktemp("cli_run")
    result = subprocess.run(
        [sys.executable, "-m", "learning.train", "--data", str(small_dataset), "--preset",
         "smoke", "--epochs", "1", "--out", str(out), "--no-progress"],
        capture_output=True, text=True,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    return out / "last.pt"


def test_eval_and_attribution_refuse_to_overwrite(checkpoint, tmp_path):
    out = tmp_path / "eval"
    args = [sys.executable, "-m", "learning.evaluate", "--policy", str(checkpoint),
            "--positions", "2", "--trials", "1", "--out", str(out), "--no-progress"]  # fmt: skip
    assert subprocess.run(args, capture_output=True).returncode == 0
    again = subprocess.run(args, capture_output=True, text=True)
    assert again.returncode == 2 and "--force" in again.stderr
    assert subprocess.run(args + ["--resume"], capture_output=True).returncode == 0
    attr = [sys.executable, "-m", "learning.attribution", "--policy", str(checkpoint),
            "--rollouts", str(out / "rollouts"), "--out", str(tmp_path / "attr"),
            "--no-progress"]  # fmt: skip
    assert subprocess.run(attr, capture_output=True).returncode == 0
    before = (tmp_path / "attr" / "attribution.npy").read_bytes()
    refused = subprocess.run(attr, capture_output=True, text=True)
    assert refused.returncode == 2 and "--force" in refused.stderr
    assert (tmp_path / "attr" / "attribution.npy").read_bytes() == before
    assert subprocess.run(attr + ["--force"], capture_output=True).returncode == 0


def test_eval_resume_keeps_older_rollouts_and_reruns_changed_options(checkpoint, tmp_path):
    """A rollout cached before ``image_lowpass_hz`` existed resumes as its default (off); one
    run with another --image-lowpass-hz is run again and records it; a bad cutoff exits 2."""
    out = tmp_path / "eval"
    args = [sys.executable, "-m", "learning.evaluate", "--policy", str(checkpoint),
            "--positions", "2", "--trials", "1", "--out", str(out), "--no-progress"]  # fmt: skip
    # --resume from the start: rollouts record the checkpoint's digest, which resuming checks.
    assert subprocess.run(args + ["--resume"], capture_output=True).returncode == 0
    (cached,) = (out / "rollouts").rglob("*.json")
    row = json.loads(cached.read_text())
    assert row["options"]["image_lowpass_hz"] == 0.0
    del row["options"]["image_lowpass_hz"]  # as written before the option existed
    cached.write_text(json.dumps(row) + "\n")
    assert subprocess.run(args + ["--resume"], capture_output=True).returncode == 0
    assert "image_lowpass_hz" not in json.loads(cached.read_text())["options"]  # reused
    filtered = args + ["--resume", "--image-lowpass-hz", "5"]
    assert subprocess.run(filtered, capture_output=True).returncode == 0
    assert json.loads(cached.read_text())["options"]["image_lowpass_hz"] == 5.0  # run again
    bad = subprocess.run(args + ["--force", "--image-lowpass-hz", "40"], capture_output=True)
    assert bad.returncode == 2 and b"--image-lowpass-hz" in bad.stderr


def test_train_force_starts_over_and_refuses_without_it(checkpoint, small_dataset):
    args = [sys.executable, "-m", "learning.train", "--data", str(small_dataset), "--preset",
            "smoke", "--epochs", "1", "--out", str(checkpoint.parent), "--no-progress"]  # fmt: skip
    refused = subprocess.run(args, capture_output=True, text=True)
    assert refused.returncode == 2 and "--force" in refused.stderr
    assert subprocess.run(args + ["--force"], capture_output=True).returncode == 0


def test_eval_stops_cleanly_on_sigterm(checkpoint, tmp_path):
    out = tmp_path / "eval"
    proc = subprocess.Popen(
        [sys.executable, "-m", "learning.evaluate", "--policy", str(checkpoint), "--trials", "5",
         "--out", str(out), "--no-progress"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    deadline = time.time() + 120
    while not list((out / "rollouts").rglob("*.json")) and time.time() < deadline:
        time.sleep(0.1)  # the first rollout is done: it is evaluating
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and "SIGTERM" in err and "Traceback" not in err
    assert "--resume" in err and not (out / "success.json").exists()


def test_export_stops_cleanly_on_sigterm(small_dataset, tmp_path):
    out = tmp_path / "ds"
    proc = subprocess.Popen(
        [sys.executable, "-m", "learning.export", str(small_dataset), "--out", str(out),
         "--no-progress"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    partial = tmp_path / "ds.partial"
    deadline = time.time() + 120
    while not partial.exists() and time.time() < deadline:
        time.sleep(0.02)  # the first episode is being written
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and "SIGTERM" in err and "Traceback" not in err
    assert not out.exists() and not partial.exists()
