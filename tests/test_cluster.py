"""--executor ray: bilateral-eval's rollouts as Ray tasks on a local cluster give the committed
table byte for byte, survive a killed worker, and the options fail clearly (exit code 2)."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from learning.evaluate import main as eval_main
from tests.fixtures import CHUNKED_CHECKPOINT

ROOT = Path(__file__).resolve().parents[1]
#: bilateral-eval --policy tests/data/chunked-mlp-w-s0.pt --positions 4.5 --trials 2 --seed 1,
#: written by the local executor.
COMMITTED = ROOT / "tests" / "data" / "eval_chunked_p4.5_seed1" / "success.json"


def _rollout_tasks() -> list[int]:
    """PIDs of Ray workers running a rollout now (their process title names the task)."""
    pids = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                title = (entry / "cmdline").read_bytes()
            except OSError:
                continue
            if title.startswith(b"ray::_remote_rollout"):
                pids.append(int(entry.name))
    return pids


def test_a_ray_evaluation_with_a_killed_worker_gives_the_committed_table_byte_for_byte(tmp_path):
    out = tmp_path / "eval"
    args = [sys.executable, "-m", "learning.evaluate", "--policy",
            str(CHUNKED_CHECKPOINT.relative_to(ROOT)), "--positions", "4.5", "--trials", "2",
            "--seed", "1", "--out", str(out), "--workers", "2", "--executor", "ray",
            "--no-progress"]  # fmt: skip
    run = subprocess.Popen(args, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    killed = None
    deadline = time.monotonic() + 240
    while killed is None and run.poll() is None and time.monotonic() < deadline:
        running = _rollout_tasks()
        if running:
            time.sleep(1.0)  # mid-rollout
            killed = running[0]
            os.kill(killed, signal.SIGKILL)
        time.sleep(0.05)
    output = run.communicate(timeout=600)[0].decode()
    assert run.returncode == 0, output
    assert killed is not None, "no rollout task was seen running"
    assert (out / "success.json").read_bytes() == COMMITTED.read_bytes()
    rows = json.loads((out / "success.json").read_text())["models"]
    (model,) = rows.values()
    assert [r["trial"] for r in model["rollouts"]] == [0, 1]  # none lost, none twice


def test_the_force_task_evaluates_on_ray_as_it_does_locally(tmp_path):
    policy = ROOT / "results/wipe_contact/models/recipe-bilateral-s1.pt"
    base = ["--task", "wipe", "--policy", str(policy), "--heights", "2", "--trials", "1",
            "--horizon-scale", "0.2", "--no-progress"]  # fmt: skip
    assert eval_main([*base, "--out", str(tmp_path / "local")]) == 0
    assert eval_main([*base, "--out", str(tmp_path / "ray"), "--executor", "ray"]) == 0
    local, ray_ = ((tmp_path / d / "success.json").read_bytes() for d in ("local", "ray"))
    assert local == ray_ and json.loads(local)["rollouts"][0]["seed"] == 50_500


def test_executor_options_fail_clearly(tmp_path, capsys, monkeypatch):
    args = ["--policy", str(CHUNKED_CHECKPOINT), "--out", str(tmp_path / "e"), "--trials", "1"]
    with pytest.raises(SystemExit) as exit_:
        eval_main([*args, "--address", "auto"])
    assert exit_.value.code == 2 and "--address is for --executor ray" in capsys.readouterr().err
    monkeypatch.setitem(sys.modules, "ray", None)  # as on an install without the extra
    with pytest.raises(SystemExit) as exit_:
        eval_main([*args, "--executor", "ray"])
    err = capsys.readouterr().err
    assert exit_.value.code == 2 and "'cluster' extra" in err and "make setup" in err
    assert not (tmp_path / "e").exists()


def test_bilateral_select_chooses_on_ray_as_it_does_locally(tmp_path):
    import shutil

    from learning.selection import main as select_main

    committed = ROOT / "results/wipe_contact/models/recipe-bilateral-s1.pt"
    a, b = tmp_path / "a.pt", tmp_path / "b.pt"
    shutil.copy(committed, a)
    shutil.copy(committed, b)
    base = ["--task", "wipe", "--policy", str(a), str(b), "--heights", "2", "--trials", "1",
            "--horizon-scale", "0.2", "--no-progress"]  # fmt: skip
    assert select_main([*base, "--out", str(tmp_path / "local")]) == 0
    assert select_main([*base, "--out", str(tmp_path / "ray"), "--executor", "ray"]) == 0
    local, ray_ = (json.loads((tmp_path / d / "selection.json").read_text())
                   for d in ("local", "ray"))  # fmt: skip
    assert local == ray_ and local["ranking"][0]["path"] == str(a)
