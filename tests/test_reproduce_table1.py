"""tools/research/reproduce_table1.py end to end at smoke size: every stage, resume, errors."""

import json
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import pytest

pytestmark = pytest.mark.research  # a research tool's test: make test-research

ROOT = Path(__file__).resolve().parents[1]
TOOL = ROOT / "tools" / "research" / "reproduce_table1.py"
SMALL = ["--preset", "smoke", "--positions", "0", "4", "--per-position", "2", "--seeds", "0"]


def _tool(*args):
    return subprocess.run(
        [sys.executable, str(TOOL), "--no-progress", *map(str, args)],
        capture_output=True,
        text=True,
        cwd=ROOT,
    )


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    out = tmp_path_factory.mktemp("table1")
    result = _tool("--out", out, *SMALL, "--stages", "collect", "train")
    assert result.returncode == 0, result.stderr + result.stdout
    return out, result.stdout


def test_collect_and_train_all_four_models(trained):
    out, stdout = trained
    summary = json.loads((out / "data" / "summary.json").read_text())
    assert summary["total"]["episodes"] == 4  # 2 positions x 2 (1 training + 1 validation)
    names = ["mlp-wo-s0", "mlp-w-s0", "ss-wo-s0", "ss-w-s0"]
    for name in names:
        done = json.loads((out / "runs" / name / "done.json").read_text())
        assert done["epochs"] == 3  # the smoke preset's epochs
        config = json.loads((out / "runs" / name / "config.json").read_text())["model"]
        assert config["encoder"] == ("mlp" if name.startswith("mlp") else "spatial-softmax")
        assert config["each_layer_input"] == ("-w-" in name)
    manifest = json.loads((out / "manifest.json").read_text())
    assert len([c for c in manifest["commands"] if "learning.train" in c]) == 4
    assert manifest["stages"]["collect"]["seconds"] > 0
    assert manifest["invocations"][0]["commit"]
    # The releases that change the numbers (a MuJoCo release moves re-collected data).
    import mujoco
    import torch

    packages = manifest["invocations"][0]["packages"]
    assert packages["mujoco"] == mujoco.__version__
    assert packages["torch"] == torch.__version__
    if Path("/proc/cpuinfo").exists():
        assert manifest["machine"]["cpu_model"] in Path("/proc/cpuinfo").read_text()
    assert manifest["machine"]["cpu_capability"] == torch.backends.cpu.get_cpu_capability()


def test_resume_skips_finished_work_and_resumes_a_killed_training(trained):
    out, _ = trained
    run = out / "runs" / "mlp-w-s0"
    (run / "done.json").unlink()  # as if the tool had been killed during this training
    before = (run / "log.csv").read_text()
    result = _tool("--out", out, *SMALL, "--stages", "collect", "train")
    assert result.returncode == 0, result.stderr
    assert "already holds 4 demonstrations" in result.stdout
    assert "3 of 4 trainings done" in result.stdout
    assert "start mlp-w-s0 (resumed)" in result.stdout
    assert (run / "log.csv").read_text() == before  # nothing retrained: all 3 epochs were done
    assert (run / "done.json").exists()


def test_spent_budget_finishes_a_begun_seed_but_begins_no_new_one(trained):
    out, _ = trained
    for name in ("ss-wo-s0", "ss-w-s0"):
        (out / "runs" / name / "done.json").unlink()  # seed 0 begun, two of its models unfinished
    args = ["--out", out, *SMALL[:-1], "0", "1", "--stages", "train", "--budget-minutes", "0"]
    result = _tool(*args)
    assert result.returncode == 0, result.stderr
    assert (
        "start ss-wo-s0 (resumed)" in result.stdout and "start ss-w-s0 (resumed)" in result.stdout
    )
    assert "not started: ['ss-wo-s1', 'ss-w-s1', 'mlp-wo-s1', 'mlp-w-s1']" in result.stdout
    assert not (out / "runs" / "mlp-wo-s1").exists()


def test_training_progress_names_the_epochs_and_the_time_left(tmp_path):
    """The train stage's minute line: epochs logged of the asked, and the time left at the
    median of the newest 10 epochs (older slow epochs do not count)."""
    tool = _load_tool()
    run = tmp_path / "ss-wo-s5"
    run.mkdir()
    assert tool.training_progress(run, 800) == "ss-wo-s5 epoch 0/800"
    seconds = [60.0] * 12 + [30.0] * 10  # slow epochs (a compile, a shared core), then 30 s
    rows = [f"{e},0.01,0.02,{t}" for e, t in enumerate(seconds)]
    (run / "log.csv").write_text("epoch,train_loss,val_loss,seconds\n" + "\n".join(rows) + "\n")
    assert tool.training_progress(run, 800) == "ss-wo-s5 epoch 22/800 (~6.5 h left)"  # 778 x 30
    assert tool.training_progress(run, 30) == "ss-wo-s5 epoch 22/30 (~4 min left)"
    assert tool.training_progress(run, 22) == "ss-wo-s5 epoch 22/22"
    # A wall budget that ends the run before its epochs: the budget's time left (22 epochs
    # have spent 17 min), and the epochs' estimate when they end it first.
    assert (
        tool.training_progress(run, 800, budget_minutes=24)
        == "ss-wo-s5 epoch 22/800 (~7 min left of its 24-min budget)"
    )
    assert (
        tool.training_progress(run, 30, budget_minutes=60) == "ss-wo-s5 epoch 22/30 (~4 min left)"
    )
    assert (
        tool.training_progress(run, 800, budget_minutes=0) == "ss-wo-s5 epoch 22/800 (~6.5 h left)"
    )


def test_trainings_begin_seed_major_and_spatial_softmax_first_within_a_group():
    """The long spatial-softmax trainings begin first within each seed and budget group, so
    with two lanes the CNN+MLP ones fill the other; seeds and groups keep their order."""
    tool = _load_tool()

    t1 = tool.Protocol(study="table1", seeds=(0, 1))
    names = [t1.run_name(v, s) for v, s in tool.training_jobs(t1)]
    assert names == [f"{v}-s{s}" for s in (0, 1) for v in ("ss-wo", "ss-w", "mlp-wo", "mlp-w")]
    oq = tool.Protocol(study="open-questions", seeds=(0, 1))
    jobs = tool.training_jobs(oq)
    assert sorted(jobs, key=lambda j: j[1]) == jobs  # seed-major
    seed0 = [v for v, s in jobs if s == 0]
    assert sorted(seed0, key=lambda v: v.name) == sorted(oq.variants(), key=lambda v: v.name)
    groups = list(dict.fromkeys(v.group for v in oq.variants()))
    assert [groups.index(v.group) for v in seed0] == sorted(groups.index(v.group) for v in seed0)
    for group in groups:
        encoders = [v.encoder for v in seed0 if v.group == group]
        assert encoders == sorted(encoders, key=lambda e: e != "spatial-softmax"), group


def test_eval_attribution_and_report(trained):
    out, _ = trained
    result = _tool(
        "--out", out, *SMALL, "--stages", "eval", "attribution", "report",
        "--eval-positions", "2", "--trials", "1", "--workers", "1",
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    success = json.loads((out / "success.json").read_text())
    assert len(success["models"]) == 4 and success["positions"] == [2.0]
    labels = {
        (m["label"]["encoder"], m["label"]["each_layer_input"]) for m in success["models"].values()
    }
    assert labels == {
        ("CNN + MLP", "w/"),
        ("CNN + MLP", "w/o"),
        ("CNN + spatial softmax", "w/"),
        ("CNN + spatial softmax", "w/o"),
    }
    for name in ("success.csv", "success.md", "success.png", "loss.png", "report.md"):
        assert (out / name).stat().st_size > 0
    report = (out / "report.md").read_text()
    assert "| CNN + spatial softmax | w/ | paper | 80 |" in report  # the paper's value at 2
    assert "ours, seed 0" in report and "theta_0 slope" in report
    manifest = json.loads((out / "manifest.json").read_text())
    own = manifest["invocations"][-1]["stage_seconds"]
    assert set(own) == {"eval", "attribution", "report"}  # this invocation's stages only
    assert "| stage | all invocations |" in report
    assert f"invocation {len(manifest['invocations'])} (" in report
    for name in ("mlp-wo-s0", "mlp-w-s0", "ss-wo-s0", "ss-w-s0"):
        assert (out / "attribution" / f"{name}.png").exists()
        model = out / "models" / f"{name}.pt"
        assert 0 < model.stat().st_size <= 5e6
    # A second evaluation reuses every finished rollout (resume) and gives the same table.
    cached = sorted((out / "rollouts").rglob("*.json"))
    assert len(cached) == 4
    stamps = [p.stat().st_mtime_ns for p in cached]
    again = _tool(
        "--out", out, *SMALL, "--stages", "eval", "--eval-positions", "2", "--trials", "1",
    )  # fmt: skip
    assert again.returncode == 0
    assert [p.stat().st_mtime_ns for p in cached] == stamps  # not run again
    assert json.loads((out / "success.json").read_text())["models"] == success["models"]


def test_bad_input_is_an_error(tmp_path):
    result = _tool("--out", tmp_path / "x", "--positions", "7")
    assert result.returncode == 2 and "7" in result.stderr
    result = _tool("--out", tmp_path / "x", "--config", tmp_path / "missing.toml")
    assert result.returncode == 2 and "missing.toml" in result.stderr


def test_demonstrations_of_another_operator_are_refused(trained, tmp_path):
    """--flow-through names how the demonstrations were collected: data collected without it
    is refused for a flowing protocol (exit 2, the path named, nothing written there)."""
    table1, _ = trained
    before = sorted(p.name for p in (table1 / "data" / "episodes").iterdir())
    result = _tool(
        "--out", tmp_path / "flow", "--data", table1 / "data", *SMALL,
        "--flow-through", "approach", "--stages", "collect",
    )  # fmt: skip
    assert result.returncode == 2, result.stderr + result.stdout
    assert "flow_through" in result.stderr and str(table1 / "data") in result.stderr
    assert sorted(p.name for p in (table1 / "data" / "episodes").iterdir()) == before
    result = _tool("--out", tmp_path / "x", "--flow-through", "hover", "--stages", "collect")
    assert result.returncode == 2 and "hover" in result.stderr
    # The protocol's operator reaches the collection: its dataset says how it was collected.
    flowing = tmp_path / "flowing"
    result = _tool(
        "--out", flowing, "--positions", "1", "--per-position", "2", "--flow-through",
        "approach", "--detour-probability", "1", "--stages", "collect",
    )  # fmt: skip
    assert result.returncode == 0, result.stderr + result.stdout
    summary = json.loads((flowing / "data" / "summary.json").read_text())
    assert summary["operator"] == {
        "flow_through": ["approach"],
        "detour_probability": [1.0],
        "detoured": 2,
    }
    assert summary["total"]["lifted"] == 2
    # The same data under a protocol without detours, or a probability out of range: exit 2.
    result = _tool(
        "--out", tmp_path / "straight", "--data", flowing / "data", "--positions", "1",
        "--per-position", "2", "--flow-through", "approach", "--stages", "collect",
    )  # fmt: skip
    assert result.returncode == 2 and "detour probability [1.0]" in result.stderr
    result = _tool("--out", tmp_path / "y", "--detour-probability", "1.5", "--stages", "collect")
    assert result.returncode == 2 and "--detour-probability" in result.stderr


def test_open_questions_reuse_table1_runs_and_train_the_variants(trained, tmp_path):
    table1, _ = trained
    out = tmp_path / "oq"
    variants = ["mlp-wo", "mlp-w", "mlp-first-output", "mlp-w-clip"]
    result = _tool(
        "--study", "open-questions", "--out", out, "--data", table1 / "data", "--reuse", table1,
        *SMALL, "--variants", *variants, "--stages", "collect", "train", "eval", "report",
        "--eval-positions", "2", "--trials", "1", "--workers", "1",
    )  # fmt: skip
    assert result.returncode == 0, result.stderr + result.stdout
    assert not (out / "data").exists()  # the given demonstrations were used, none collected
    for name in ("mlp-wo-s0", "mlp-w-s0"):  # same data and configuration: copied, not trained
        source = (out / "runs" / name / "REUSED_FROM.txt").read_text().strip()
        assert source == str((table1 / "runs" / name).resolve())
        assert (out / "runs" / name / "log.csv").read_text() == (
            table1 / "runs" / name / "log.csv"
        ).read_text()
    assert "2 of 4 trainings done; 2 to run" in result.stdout
    config = json.loads((out / "runs" / "mlp-first-output-s0" / "config.json").read_text())
    assert config["model"]["feature_mask"] == [True, False, True]  # smoke: 2 LSTM layers
    assert config["train"]["clip_min_steps"] == 0
    clip = json.loads((out / "runs" / "mlp-w-clip-s0" / "config.json").read_text())
    assert clip["train"]["clip_min_steps"] == 100 and clip["model"]["feature_mask"] is None
    report = (out / "report.md").read_text()
    for title in ("Which layers need the image?", "random temporal clipping", "image-shift"):
        assert title in report
    assert "| first layer + output | 101 | 0 |" in report
    # Four models of several questions: each question shows the selected models only.
    assert "| output layer only |" not in report and "| w/o, clipped" not in report
    assert len(json.loads((out / "success.json").read_text())["models"]) == 4


def test_a_run_with_another_configuration_is_not_reused(trained, tmp_path):
    table1, _ = trained
    out = tmp_path / "other"
    result = _tool(
        "--study", "open-questions", "--out", out, "--data", table1 / "data", "--reuse", table1,
        *SMALL, "--epochs", "2", "--variants", "mlp-w", "--stages", "train",
        "--budget-minutes", "0",
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert "differs from mlp-w-s0" in result.stdout
    assert not (out / "runs" / "mlp-w-s0").exists()
    bad = _tool("--study", "open-questions", "--out", out, "--variants", "ss-first-half")
    assert bad.returncode == 2 and "ss-first-half" in bad.stderr


def _load_tool():
    """The experiment package's public names as one namespace (its modules share no name)."""
    import importlib
    import types

    names = {}
    for module in ("studies", "protocol", "recipes", "provenance", "configs", "runs",
                   "schedule", "stages", "report_sections", "report", "cli"):  # fmt: skip
        loaded = importlib.import_module(f"tools.research.experiment.{module}")
        names.update({k: v for k, v in vars(loaded).items() if not k.startswith("__")})
    return types.SimpleNamespace(**names)


def test_noise_and_spatial_softmax_variants_train_what_they_say(tmp_path):
    """The configurations bilateral-train gets (at the table1 preset's 6 layers): the noise
    variants change only where the noise is drawn or its variance, ss-second-half only the
    mask, and the open questions' spatial-softmax baselines are Table I's (so they are reused,
    not retrained)."""
    tool = _load_tool()
    oq = tool.Protocol(study="open-questions")
    t1 = tool.Protocol(study="table1")
    variants = {v.name: v for v in tool.STUDIES["open-questions"]}
    table1 = {v.name: v for v in tool.STUDIES["table1"]}

    def config(proto, variant):
        return tool.expected_config(tmp_path, proto, variant, 0)

    noise = config(oq, variants["mlp-w-noise-norm"])
    base = config(t1, table1["mlp-w"])
    assert noise["train"].pop("input_noise_space") == "normalised"
    assert base["train"].pop("input_noise_space") == "raw"
    assert noise == base
    louder = config(oq, variants["mlp-w-noise-x2"])
    assert louder["train"].pop("input_noise_var") == 0.04
    assert base["train"].pop("input_noise_var") == 0.01
    louder["train"].pop("input_noise_space")
    assert louder == base
    loudest = config(oq, variants["mlp-w-noise-x3"])
    assert loudest["train"].pop("input_noise_var") == 0.09
    loudest["train"].pop("input_noise_space")
    assert loudest == base
    half = config(oq, variants["ss-second-half"])
    assert half["model"]["feature_mask"] == [False, False, False, True, True, True, False]
    assert half["model"]["encoder"] == "spatial-softmax"
    assert half["train"]["max_minutes"] == 55.0  # the same wall budget as ss-w
    for name in ("ss-wo", "ss-w"):
        assert config(oq, variants[name]) == config(t1, table1[name])
    assert half["train"]["encoder_chunk_frames"] == 32 and half["train"]["encoder_compile"]
    unlimited = replace(oq, train_minutes={"mlp": None, "spatial-softmax": None})
    long_w = config(unlimited, variants["ss-w-300"])
    short_w = config(t1, table1["ss-w"])
    assert long_w["train"].pop("epochs") == 300 and long_w["train"].pop("max_minutes") is None
    short_w["train"].pop("epochs"), short_w["train"].pop("max_minutes")
    assert long_w == short_w


def test_a_run_with_other_speed_settings_is_reused(trained, tmp_path):
    """encoder_chunk_frames / encoder_compile change only the speed: a finished run trained
    with other values (or before they existed) is reused."""
    import shutil

    table1, _ = trained
    source = tmp_path / "source"
    shutil.copytree(table1, source, ignore=shutil.ignore_patterns(".lock"))
    manifest = json.loads((source / "manifest.json").read_text())
    manifest["protocol"]["data"] = str(table1 / "data")
    (source / "manifest.json").write_text(json.dumps(manifest))
    path = source / "runs" / "ss-w-s0" / "config.json"
    config = json.loads(path.read_text())
    config["train"]["encoder_chunk_frames"] = 7
    config["train"].pop("encoder_compile", None)
    path.write_text(json.dumps(config))
    out = tmp_path / "again"
    result = _tool(
        "--out", out, "--data", table1 / "data", "--reuse", source, *SMALL,
        "--variants", "ss-w", "--stages", "train",
    )  # fmt: skip
    assert result.returncode == 0, result.stderr + result.stdout
    assert "ss-w-s0 reused from" in result.stdout
    assert (out / "runs" / "ss-w-s0" / "REUSED_FROM.txt").exists()


def test_first_frame_variants_change_only_the_image_frames(tmp_path):
    """mlp-w-first-frame / mlp-wo-first-frame are Table I's mlp-w / mlp-wo with the image held
    at the first frame (a [model] override), nothing else."""
    tool = _load_tool()
    oq = tool.Protocol(study="open-questions")
    t1 = tool.Protocol(study="table1")
    variants = {v.name: v for v in tool.STUDIES["open-questions"]}
    table1 = {v.name: v for v in tool.STUDIES["table1"]}
    for name in ("mlp-w", "mlp-wo"):
        held = tool.expected_config(tmp_path, oq, variants[f"{name}-first-frame"], 0)
        base = tool.expected_config(tmp_path, t1, table1[name], 0)
        assert held["model"].pop("image_frames") == "first"
        assert base["model"].pop("image_frames") == "live"
        assert held == base
    toml = (tmp_path / "configs" / "mlp-w-first-frame.toml").read_text()
    assert 'image_frames = "first"' in toml


def test_future_variant_adds_only_the_future_target(tmp_path):
    """mlp-w-future is Table I's mlp-w with the future head's horizons (a [model] override) and
    the default loss weight, nothing else; the TOML it writes loads back to the same horizons."""
    from learning.config import Config

    tool = _load_tool()
    oq = tool.Protocol(study="open-questions")
    t1 = tool.Protocol(study="table1")
    studies = {name: {v.name: v for v in tool.STUDIES[name]} for name in tool.STUDIES}
    # (variant, its twin without the target, the twin's protocol); ss-w keeps its 55-minute
    # budget and speed settings.
    pairs = (
        ("mlp-w-future", "mlp-w", t1),
        ("ss-w-future", "ss-w", t1),
        ("mlp-second-half-future", "mlp-second-half", oq),
    )
    for name, twin, proto in pairs:
        with_future = tool.expected_config(tmp_path, oq, studies["open-questions"][name], 0)
        base = tool.expected_config(tmp_path, proto, studies[proto.study][twin], 0)
        assert with_future["model"].pop("future_steps") == [10, 25, 50, 100], name
        assert base["model"].pop("future_steps") == [], name
        assert with_future == base, name
    path = tmp_path / "configs" / "mlp-w-future.toml"
    assert Config.load(path).model.future_steps == (10, 25, 50, 100)


def test_combined_variants_are_their_parts_and_nothing_else(tmp_path):
    """The combinations judged in results/combined are exactly their parts: mlp-w-noise-x2-future
    is mlp-w-future with noise std x2 (= mlp-w-noise-x2 with the future target), and
    mlp-second-half-noise-x2 is mlp-second-half with noise std x2."""
    tool = _load_tool()
    oq = tool.Protocol(study="open-questions")
    variants = {v.name: v for v in tool.STUDIES["open-questions"]}

    def config(name):
        return tool.expected_config(tmp_path, oq, variants[name], 0)

    both = config("mlp-w-noise-x2-future")
    future, noise = config("mlp-w-future"), config("mlp-w-noise-x2")
    assert both["train"]["input_noise_var"] == 0.04 and future["train"]["input_noise_var"] == 0.01
    assert both["model"]["future_steps"] == [10, 25, 50, 100] == future["model"]["future_steps"]
    future["train"]["input_noise_var"] = 0.04
    assert both == future
    noise["model"]["future_steps"] = [10, 25, 50, 100]
    assert both == noise
    masked = config("mlp-second-half-noise-x2")
    half = config("mlp-second-half")
    assert masked["model"]["feature_mask"] == [False, False, False, True, True, True, False]
    assert masked["train"].pop("input_noise_var") == 0.04
    assert half["train"].pop("input_noise_var") == 0.01
    assert masked == half


def test_a_report_shows_the_questions_of_its_models():
    """A report of one question's models (results/combined) shows that question alone; a report
    of a few scattered models shows each question that has one, with those rows only."""
    tool = _load_tool()
    titles = {name: title for name, title, _ in tool.QUESTIONS}
    names = next(models for name, _, models in tool.QUESTIONS if name == "combined")
    assert tool.shown_questions(set(names)) == [(titles["combined"], names)]
    every = {v.name for v in tool.STUDIES["open-questions"]}
    assert len(tool.shown_questions(every)) == len(tool.QUESTIONS)
    shown = dict(tool.shown_questions({"mlp-w-future", "ss-w-300"}))
    assert shown == {
        titles["future"]: ("mlp-w-future",),
        titles["combined"]: ("mlp-w-future",),
        titles["length"]: ("ss-w-300",),
    }


def test_the_average_checkpoint_is_made_and_evaluated(trained, tmp_path):
    """--checkpoint average: refused before training when no weights are kept; otherwise each
    run's newest --average-last kept checkpoints are averaged into RUN/average.pt, which is
    what the table, the committed model and the report name."""
    table1, _ = trained
    common = [*SMALL, "--data", table1 / "data", "--variants", "mlp-w", "--checkpoint", "average"]
    refused = _tool("--out", tmp_path / "none", *common, "--stages", "train")
    assert refused.returncode == 2 and "keeps no checkpoints" in refused.stderr
    assert not (tmp_path / "none" / "runs").exists()

    kept = tmp_path / "kept.toml"
    kept.write_text("[train]\nkeep_every = 1\n")
    out = tmp_path / "avg"
    result = _tool(
        "--out", out, *common, "--average-last", "2", "--config", kept,
        "--stages", "train", "eval", "report", "--eval-positions", "2", "--trials", "1",
        "--workers", "1",
    )  # fmt: skip
    assert result.returncode == 0, result.stderr + result.stdout
    import torch

    run = out / "runs" / "mlp-w-s0"
    state = torch.load(run / "average.pt", weights_only=False)
    assert [a["epoch"] for a in state["averaged_from"]] == [1, 2]  # epochs 2 and 3 of 3
    success = json.loads((out / "success.json").read_text())
    assert list(success["models"]) == [str(run / "average.pt")]
    committed = torch.load(out / "models" / "mlp-w-s0.pt", weights_only=False)
    assert all(torch.equal(committed["model"][k], v) for k, v in state["model"].items())
    manifest = json.loads((out / "manifest.json").read_text())
    assert any(c.startswith("bilateral-average --run") for c in manifest["commands"])
    assert "newest 2 kept checkpoints" in (out / "report.md").read_text()

    # More than the run keeps: said when its training ends, refused before any rollout.
    short = tmp_path / "short"
    result = _tool(
        "--out", short, *common, "--average-last", "5", "--config", kept,
        "--stages", "train", "eval", "--eval-positions", "2", "--trials", "1", "--workers", "1",
    )  # fmt: skip
    message = "--average-last 5: mlp-w-s0 kept 3 (epoch_NNNN.pt); --average-last 3 is the most"
    assert f"train: warning: --checkpoint average {message}" in result.stdout
    assert result.returncode == 2 and message in result.stderr
    assert not (short / "rollouts").exists() and not (short / "success.json").exists()


def test_select_stage_validates_each_models_seeds_apart_from_the_evaluation(trained, tmp_path):
    """--validation-seed: the seeds of a model are rolled out at the training positions with
    that seed (never the evaluation's), the choice is written per model and reported."""
    import shutil

    from robot_model import seeds

    out = tmp_path / "select"
    shutil.copytree(trained[0], out)
    two = [*SMALL[:-1], "0", "1", "--variants", "mlp-w"]
    refused = _tool("--out", out, *two, "--stages", "select", "--validation-seed", "0")
    assert refused.returncode == 2 and "evaluation's seed" in refused.stderr
    result = _tool(
        "--out", out, *two, "--stages", "train", "select", "eval", "report",
        "--validation-seed", "1000", "--validation-trials", "1",
        "--eval-positions", "2", "--trials", "1", "--workers", "1",
    )  # fmt: skip
    assert result.returncode == 0, result.stderr + result.stdout
    selection = json.loads((out / "selection" / "mlp-w" / "selection.json").read_text())
    assert selection["seed"] == 1000 and selection["positions"] == [0.0, 4.0]
    assert sorted(r["run"] for r in selection["ranking"]) == ["mlp-w-s0", "mlp-w-s1"]
    assert selection["selected_run"] == selection["ranking"][0]["run"]
    for row in (out / "selection" / "mlp-w" / "rollouts").rglob("p*_t*.json"):
        rollout = json.loads(row.read_text())
        assert rollout["position"] in (0.0, 4.0)  # the training positions, not the table's
        assert rollout["seed"] == seeds.rollout_seed(1000, rollout["trial"], rollout["position"])
    assert len(list((out / "selection" / "mlp-w" / "rollouts").rglob("p*_t*.json"))) == 4
    report = (out / "report.md").read_text()
    assert "## The seed chosen by closed-loop validation" in report
    lifted = {r["seed"]: r["lifted"] for r in selection["ranking"]}
    assert f"| mlp-w | s0 {lifted[0]}/2, s1 {lifted[1]}/2 | {selection['selected_run']} |" in report
    manifest = json.loads((out / "manifest.json").read_text())
    assert "select" in manifest["stages"]


def test_more_epochs_resume_finished_runs_and_fewer_are_refused(trained, tmp_path):
    """--epochs raised on a finished --out continues its runs from last.pt (the first epochs
    stay as trained); lowered, it is refused with exit 2 and nothing changes."""
    import shutil

    src, _ = trained
    out = tmp_path / "longer"
    shutil.copytree(src, out)
    run = out / "runs" / "mlp-w-s0"
    before = (run / "log.csv").read_text().splitlines()
    assert len(before) == 1 + 3  # header + the smoke preset's 3 epochs
    # Without the train stage the 3-epoch run is not evaluated under a 5-epoch protocol:
    # it is named as left out, and with nothing left the call is refused.
    result = _tool(
        "--out", out, *SMALL, "--variants", "mlp-w", "--stages", "eval", "--epochs", "5",
        "--eval-positions", "2", "--trials", "1",
    )  # fmt: skip
    assert result.returncode == 2, result.stderr + result.stdout
    assert "mlp-w-s0 left out: trained for 3 epochs, the protocol asks for 5" in result.stdout
    assert "no run is trained for this protocol" in result.stderr
    assert (
        not (out / "success.json").exists()
        or (out / "success.json").read_bytes() == (src / "success.json").read_bytes()
    )
    args = ["--out", out, *SMALL, "--variants", "mlp-w", "--stages", "train"]
    result = _tool(*args, "--epochs", "5")
    assert result.returncode == 0, result.stderr + result.stdout
    assert "mlp-w-s0 was trained for 3 epochs; resuming it to 5" in result.stdout
    assert "start mlp-w-s0 (resumed)" in result.stdout
    after = (run / "log.csv").read_text().splitlines()
    assert after[: len(before)] == before and len(after) == 1 + 5
    assert json.loads((run / "done.json").read_text())["epochs"] == 5
    assert json.loads((run / "config.json").read_text())["train"]["epochs"] == 5
    # The same request again: nothing to do.
    result = _tool(*args, "--epochs", "5")
    assert result.returncode == 0 and "1 of 1 trainings done; 0 to run" in result.stdout
    # Fewer epochs than trained: refused, the run untouched.
    result = _tool(*args, "--epochs", "4")
    assert result.returncode == 2
    assert str(run) in result.stderr and "trained for 5 epochs" in result.stderr
    assert (run / "log.csv").read_text().splitlines() == after
    # Collecting alone uses no run, so it is not refused for them (the data are kept).
    result = _tool("--out", out, *SMALL, "--stages", "collect", "--epochs", "4")
    assert result.returncode == 0, result.stderr + result.stdout
    assert (run / "log.csv").read_text().splitlines() == after


def test_ensemble_stage_averages_every_finished_seed_paired_with_the_table(trained, tmp_path):
    """--ensemble: per model, the ensemble of all its finished seeds' evaluated checkpoints,
    rolled out with the table's perturbations, reported beside its members, and written again
    under models/ so that bilateral-eval re-runs it from the committed files."""
    import shutil

    from learning.ensemble import ensemble_members

    out = tmp_path / "ens"
    shutil.copytree(trained[0], out)
    common = ["--eval-positions", "2", "--trials", "1", "--workers", "1"]
    one = _tool("--out", out, *SMALL, "--variants", "mlp-w", "--stages", "ensemble", "--ensemble")
    assert one.returncode == 0, one.stderr + one.stdout
    assert "mlp-w has 1 finished seed(s); nothing to average" in one.stdout
    assert not (out / "ensembles").exists()
    two = [*SMALL[:-1], "0", "1", "--variants", "mlp-w", *common]
    result = _tool("--out", out, *two, "--stages", "train", "eval", "ensemble", "report")
    assert result.returncode == 0, result.stderr + result.stdout
    assert not (out / "ensembles").exists()  # the stage runs only with --ensemble
    result = _tool("--out", out, *two, "--stages", "ensemble", "report", "--ensemble")
    assert result.returncode == 0, result.stderr + result.stdout
    file = out / "ensembles" / "mlp-w-x2-s0-1.toml"
    assert [m.resolve() for m in ensemble_members(file)] == [
        (out / "runs" / f"mlp-w-s{s}" / "last.pt").resolve() for s in (0, 1)
    ]  # the checkpoints the table evaluated, every finished seed
    rollouts = out / "ensembles" / "rollouts" / file.stem
    ens = json.loads((rollouts / "p+2.0_t0.json").read_text())
    member = json.loads((out / "rollouts" / "mlp-w-s0" / "p+2.0_t0.json").read_text())
    assert ens["seed"] == member["seed"]  # the same perturbation as the members' own rows
    table = json.loads((out / "ensembles" / "success.json").read_text())
    (model,) = table["models"].values()
    assert model["label"]["encoder"] == "CNN + MLP (ensemble of 2)"
    report = (out / "report.md").read_text()
    assert "## Ensembles of the training seeds (a separate recipe)" in report
    by_run = {
        Path(p).parent.name: m
        for p, m in json.loads((out / "success.json").read_text())["models"].items()
    }
    alone = [100 * by_run[f"mlp-w-s{s}"]["total"] for s in (0, 1)]
    row = next(line for line in report.splitlines() if line.startswith(f"| {file.stem} |"))
    assert "| mlp-w-s0, mlp-w-s1 |" in row
    assert f"| **{100 * model['total']:.1f}** |" in row
    assert f"{min(alone):.1f}-{max(alone):.1f} ({sum(alone) / 2:.1f})" in row
    manifest = json.loads((out / "manifest.json").read_text())
    assert "ensemble" in manifest["stages"]
    # The copy under models/ names the committed checkpoints and plays the same rollout.
    copy = out / "models" / file.name
    assert [m.name for m in ensemble_members(copy)] == ["mlp-w-s0.pt", "mlp-w-s1.pt"]
    again = subprocess.run(
        [sys.executable, "-m", "learning.evaluate", "--policy", str(copy), "--positions", "2",
         "--trials", "1", "--out", str(tmp_path / "again"), "--no-progress"],
        capture_output=True, text=True, cwd=ROOT,
    )  # fmt: skip
    assert again.returncode == 0, again.stderr
    (replay,) = (tmp_path / "again" / "rollouts").rglob("p+2.0_t0.npz")
    import numpy as np

    with np.load(replay) as a, np.load(rollouts / "p+2.0_t0.npz") as b:
        assert sorted(a.files) == sorted(b.files)
        for key in a.files:
            np.testing.assert_array_equal(a[key], b[key], err_msg=key)


def test_the_recipe_trains_the_runs_it_was_measured_with(tmp_path):
    """--recipe recon_800 asks bilateral-train for exactly the configurations of the counted
    runs (the configurations of the checkpoints of results/ss800_fresh, results/ss800 and
    results/lstm64, kept in tests/data; every field), spatial softmax 800 epochs with the
    preset's 96-wide LSTM and CNN+MLP 600 with a 64-wide one, on flowing demonstrations with
    the tail average and no wall budget."""
    from learning.config import Config
    from tests.fixtures import recipe_configs

    tool = _load_tool()
    _, proto = tool.parse(["--out", str(tmp_path), "--recipe", "recon_800"])
    assert proto.flow_through == ("approach",) and proto.detour_probability == 0.0
    assert proto.checkpoint == "average" and proto.average_last == 5
    assert proto.train_minutes == {"mlp": None, "spatial-softmax": None}
    assert proto.recipe == str(ROOT / "tools" / "research" / "recipes" / "recon_800.toml")
    variants = {v.name: v for v in tool.TABLE1}
    counted = [
        ("results/ss800_fresh/models/ss-w-s6-e800.pt", "ss-w", 6, 800),
        ("results/ss800/models/ss-w-s3-e800.pt", "ss-w", 3, 800),
        ("results/lstm64/models/mlp-w-s6-e600.pt", "mlp-w", 6, 600),
    ]
    configs = recipe_configs()
    for path, name, seed, epochs in counted:
        trained = json.loads(json.dumps(Config.from_dict(configs[path], path).to_dict()))
        asked = tool.expected_config(tmp_path, proto, variants[name], seed)
        assert asked["train"]["epochs"] == epochs
        assert asked["model"]["lstm_hidden"] == (64 if name == "mlp-w" else 96)
        assert asked == trained, path
    # A flag given beside the recipe wins; the rest of the recipe stays.
    _, short = tool.parse(
        ["--out", str(tmp_path), "--recipe", "recon_800", "--epochs", "300", "--seeds", "5"]
    )
    assert short.epochs == {"mlp": 300, "spatial-softmax": 300} and short.seeds == (5,)
    assert short.checkpoint == "average" and short.config == proto.config
    asked = tool.expected_config(tmp_path, short, variants["ss-w"], 5)
    assert asked["train"]["epochs"] == 300 and asked["train"]["grad_clip_norm"] == 0.1
    # Without a recipe: the paper-protocol defaults of results/table1.
    _, plain = tool.parse(["--out", str(tmp_path)])
    assert plain.epochs == {} and plain.checkpoint == "last" and plain.flow_through == ()
    still = tmp_path / "still.toml"  # the paper's operator, said explicitly
    still.write_text("flow_through = []\nseeds = [3]\n")
    _, paper = tool.parse(["--out", str(tmp_path), "--recipe", str(still)])
    assert paper.flow_through == () and paper.seeds == (3,)
    assert plain.train_minutes == {"mlp": None, "spatial-softmax": 55.0}
    assert tool.expected_config(tmp_path, plain, variants["ss-w"], 0)["train"]["epochs"] == 300


def test_epochs_by_encoder_resume_only_the_models_asked_for_more(trained, tmp_path):
    """A recipe's (or --epochs MLP SS) epochs per encoder: CNN+MLP kept at its 3 epochs (done,
    untouched), spatial softmax resumed from its last.pt to 4; the recipe's flow_through is
    applied (data collected without it is refused)."""
    import shutil

    src, _ = trained
    out = tmp_path / "by-encoder"
    shutil.copytree(src, out)
    recipe = tmp_path / "r.toml"
    recipe.write_text("train_minutes = 0\n[epochs]\nmlp = 3\nspatial-softmax = 4\n")
    mlp_log = (out / "runs" / "mlp-w-s0" / "log.csv").read_text()
    args = ["--out", out, *SMALL, "--variants", "mlp-w", "ss-w", "--stages", "train"]
    result = _tool(*args, "--recipe", recipe)
    assert result.returncode == 0, result.stderr + result.stdout
    assert "ss-w-s0 was trained for 3 epochs; resuming it to 4" in result.stdout
    assert "mlp-w-s0 was trained" not in result.stdout
    assert (out / "runs" / "mlp-w-s0" / "log.csv").read_text() == mlp_log
    assert json.loads((out / "runs" / "ss-w-s0" / "done.json").read_text())["epochs"] == 4
    manifest = json.loads((out / "manifest.json").read_text())["protocol"]
    assert manifest["epochs"] == {"mlp": 3, "spatial-softmax": 4}
    assert manifest["recipe"] == str(recipe.resolve())
    # The same from flags alone: nothing left to do.
    again = _tool(*args, "--epochs", "3", "4")
    assert again.returncode == 0 and "2 of 2 trainings done; 0 to run" in again.stdout
    flowing = tmp_path / "flow.toml"
    flowing.write_text('flow_through = ["approach"]\n')
    refused = _tool(
        "--out", tmp_path / "flow", "--data", src / "data", *SMALL, "--recipe", flowing,
    )  # fmt: skip
    assert refused.returncode == 2 and "flow_through" in refused.stderr, refused.stderr


def test_a_config_by_encoder_reaches_only_its_encoder(tmp_path):
    """A recipe's config table (or --config MLP SS) gives each encoder its own TOML: CNN+MLP's
    64-wide LSTM does not reach spatial softmax, which keeps the preset's 96; one file reaches
    both; three are refused."""
    tool = _load_tool()
    narrow, clip = tmp_path / "narrow.toml", tmp_path / "clip.toml"
    narrow.write_text("[model]\nlstm_hidden = 64\n[train]\ngrad_clip_norm = 0.1\n")
    clip.write_text("[train]\ngrad_clip_norm = 0.1\n")
    recipe = tmp_path / "r.toml"
    recipe.write_text('[config]\nmlp = "narrow.toml"\nspatial-softmax = "clip.toml"\n')
    variants = {v.name: v for v in tool.TABLE1}
    by_recipe = tool.parse(["--out", str(tmp_path / "a"), "--recipe", str(recipe)])[1]
    by_flags = tool.parse(["--out", str(tmp_path / "b"), "--config", str(narrow), str(clip)])[1]
    for proto in (by_recipe, by_flags):
        assert proto.config == {"mlp": str(narrow), "spatial-softmax": str(clip)}
        for name, hidden in (("mlp-w", 64), ("mlp-wo", 64), ("ss-w", 96), ("ss-wo", 96)):
            asked = tool.expected_config(tmp_path, proto, variants[name], 0)
            assert asked["model"]["lstm_hidden"] == hidden, name
            assert asked["train"]["grad_clip_norm"] == 0.1, name
    one = tool.parse(["--out", str(tmp_path / "c"), "--config", str(narrow)])[1]
    assert tool.expected_config(tmp_path, one, variants["ss-w"], 0)["model"]["lstm_hidden"] == 64
    bad = _tool("--out", tmp_path / "x", "--config", narrow, clip, narrow)
    assert bad.returncode == 2 and "--config takes one TOML" in bad.stderr, bad.stderr
    assert not (tmp_path / "x").exists()


@pytest.mark.parametrize(
    "text, named",
    [
        ("epoch = 800\n", "unknown field 'epoch'"),
        ("[epochs]\nmlp = 300\nss = 800\n", "epochs = "),
        ("[train_minutes]\nmlp = 0\n", "a table with the keys mlp and spatial-softmax"),
        ("epochs = -1\n", "epochs = -1: --epochs takes one number >= 0"),
        ("epochs = 300.5\n", "epochs = 300.5: expected whole numbers"),
        ("[epochs]\nmlp = 300\nspatial-softmax = -8\n", "got 300 -8"),
        ("train_minutes = -1\n", "--train-minutes must be >= 0"),
        ('checkpoint = "first"\n', "checkpoint = 'first'"),
        ('flow_through = ["fly"]\n', "flow_through = ['fly']"),
        ('config = "missing.toml"\n', "missing.toml: no such file"),
        ("seeds = []\n", "seeds = []: --seeds: expected at least one seed"),
        ("average_last = 0\n", "--average-last must be >= 1, got 0"),
        ("average_last = true\n", "average_last = True: expected whole numbers"),
        ("detour_probability = 1.5\n", "must be in [0, 1], got 1.5"),
        ("epochs = [300\n", "not valid TOML"),
        ('epochs = "300"\n', "epochs = '300': expected numbers, not strings"),
        ('[epochs]\nmlp = 300\nspatial-softmax = "800"\n', "expected numbers, not strings"),
        ('seeds = [5, "6"]\n', "expected numbers, not strings"),
        ('[config]\nmlp = "a.toml"\n', "{'mlp': 'a.toml'}: expected a file name or a table"),
        ("config = 3\n", "config = 3: expected TOML file names"),
    ],
)
def test_a_bad_recipe_is_refused_naming_the_file_and_field(tmp_path, text, named):
    recipe = tmp_path / "bad.toml"
    recipe.write_text(text)
    result = _tool("--out", tmp_path / "x", "--recipe", recipe)
    assert result.returncode == 2
    assert str(recipe) in result.stderr and named in result.stderr, result.stderr
    assert not (tmp_path / "x").exists()  # nothing made before the check


def test_an_unknown_recipe_name_lists_the_recipes(tmp_path):
    result = _tool("--out", tmp_path / "x", "--recipe", "recon_900")
    assert result.returncode == 2
    assert "recon_900" in result.stderr and "recon_800" in result.stderr
    for flags in (["--epochs", "300", "800", "5"], ["--epochs", "-300"]):
        bad = _tool("--out", tmp_path / "x", *flags)
        assert bad.returncode == 2 and "--epochs takes one number" in bad.stderr, flags
    bad = _tool("--out", tmp_path / "x", "--train-minutes", "0", "-55")
    assert bad.returncode == 2 and "--train-minutes must be >= 0" in bad.stderr
    assert not (tmp_path / "x").exists()


def test_runs_short_of_the_tail_average_are_named_at_once(tmp_path):
    """A wall budget can end a run with fewer kept weights than --average-last: every such run
    is named, with the largest --average-last that all allow (results/table1_60min found it
    only at the eval stage, after 49 minutes of training)."""
    from learning.average import tail_checkpoints
    from learning.checkpoint import CheckpointError

    tool = _load_tool()
    runs = []
    for name, kept in (("ss-wo-s0", 4), ("ss-w-s0", 3), ("mlp-w-s0", 14)):
        run = tmp_path / "runs" / name
        run.mkdir(parents=True)
        for k in range(1, kept + 1):
            (run / f"epoch_{10 * k:04d}.pt").write_bytes(b"")
        runs.append(run)
    _, proto = tool.parse(
        ["--out", str(tmp_path), "--checkpoint", "average", "--average-last", "5"]
    )
    message = tool.short_of_tail_average(runs, proto)
    assert message == (
        "--checkpoint average --average-last 5: ss-wo-s0 kept 4, ss-w-s0 kept 3 "
        "(epoch_NNNN.pt); --average-last 3 is the most every run allows"
    )
    assert tool.short_of_tail_average(runs[2:], proto) is None
    empty = tmp_path / "runs" / "mlp-wo-s0"
    empty.mkdir()
    assert tool.short_of_tail_average([*runs, empty], proto).endswith(
        "(epoch_NNNN.pt); a run without kept weights cannot be averaged"
    )
    _, fewer = tool.parse(
        ["--out", str(tmp_path), "--checkpoint", "average", "--average-last", "3"]
    )
    assert tool.short_of_tail_average(runs, fewer) is None
    _, last = tool.parse(["--out", str(tmp_path), "--checkpoint", "last"])
    assert tool.short_of_tail_average(runs, last) is None
    with pytest.raises(
        CheckpointError, match=r"3 kept checkpoint\(s\).*average fewer \(at most 3\)"
    ):
        tail_checkpoints(runs[1], 5)


def test_wall_time_names_each_invocation_of_a_resumed_folder():
    """A table run over several invocations (results/table1_60min: two for seed 0, one for
    seed 1) reports the stage sums and each invocation's own minutes; an invocation from
    before `stage_seconds` was recorded has no column of its own."""
    tool = _load_tool()
    one = {
        "stages": {"collect": {"seconds": 30.0}, "train": {"seconds": 600.0}},
        "invocations": [{"started": "T1", "stage_seconds": {"collect": 30.0, "train": 600.0}}],
    }
    lines = tool.wall_time_lines(one)
    assert "| stage | minutes |" in lines
    assert "| train | 10.0 |" in lines and "| total | 10.5 |" in lines
    three = {
        "stages": {
            "collect": {"seconds": 30.0},
            "train": {"seconds": 1800.0},
            "eval": {"seconds": 360.0},
        },
        "invocations": [
            {"started": "T1"},  # recorded only the sums
            {"started": "T2", "stage_seconds": {"collect": 6.0, "train": 600.0}},
            {"started": "T3", "stage_seconds": {"train": 600.0, "eval": 360.0}},
        ],
    }
    lines = tool.wall_time_lines(three)
    assert "| stage | all invocations | invocation 2 (T2) | invocation 3 (T3) |" in lines
    assert "| collect | 0.5 | 0.1 | - |" in lines
    assert "| train | 30.0 | 10.0 | 10.0 |" in lines
    assert "| eval | 6.0 | - | 6.0 |" in lines
    assert "| total | 36.5 | 10.1 | 16.0 |" in lines
    assert any("by 3 invocations" in line for line in lines)
