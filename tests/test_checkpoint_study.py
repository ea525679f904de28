"""tools/research/checkpoint_study.py on two real smoke trainings: every kept checkpoint, their
average and best are evaluated in MuJoCo at the same seeded perturbations, and tabulated per run."""

import json
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import pytest
import torch

from learning.config import Config, preset
from learning.dataset import build_training_set
from learning.train import Trainer

pytestmark = pytest.mark.research  # a research tool's test: make test-research

TOOL = Path(__file__).resolve().parents[1] / "tools" / "research" / "checkpoint_study.py"


def _tool(*args):
    return subprocess.run(
        [sys.executable, str(TOOL), "--no-progress", *map(str, args)],
        capture_output=True,
        text=True,
    )


@pytest.fixture(scope="module")
def runs(small_dataset, tmp_path_factory):
    data = build_training_set(small_dataset)
    base = preset("smoke")
    root = tmp_path_factory.mktemp("runs")
    for seed in (0, 1):
        out = root / f"mlp-w-s{seed}"
        out.mkdir()
        cfg = Config(base.model, replace(base.train, keep_every=1, seed=seed))
        torch.manual_seed(seed)
        Trainer(cfg, data, out, torch.device("cpu")).run(epochs=3, progress=False)
    return root


def test_each_kept_checkpoint_the_average_and_best_are_evaluated(runs, tmp_path):
    out = tmp_path / "study"
    args = ["--out", out, "--last", "2", "--positions", "2", "--trials", "1", "--workers", "1"]
    names = [f"demo-s{s}={runs / f'mlp-w-s{s}'}" for s in (0, 1)]
    first = _tool(*args, "--eval-seed", "3", "--run", *names, "--kinds", "average")
    assert first.returncode == 0, first.stderr
    assert len(json.loads((out / "success.json").read_text())["models"]) == 2
    average = sorted((out / "rollouts" / "demo-s0-average").glob("*.json"))
    average_stamps = [p.stat().st_mtime_ns for p in average]
    done = _tool(*args, "--eval-seed", "3", "--run", *names)
    assert done.returncode == 0, done.stderr
    success = json.loads((out / "success.json").read_text())
    kinds = ["epoch_0002", "epoch_0003", "average", "best"]
    expected = [str(runs / f"mlp-w-s{s}" / f"{k}.pt") for s in (0, 1) for k in kinds]
    assert list(success["models"]) == expected  # 8 rows, each evaluated
    assert all(len(m["rollouts"]) == 1 for m in success["models"].values())
    table = (out / "checkpoints.md").read_text()
    header = table.splitlines()[4]
    assert header == "| checkpoint | demo-s0 | demo-s1 | demo mean |"
    s0 = 100 * success["models"][expected[2]]["total"]
    s1 = 100 * success["models"][expected[6]]["total"]
    assert f"| **average** | {s0:.1f} | {s1:.1f} | {(s0 + s1) / 2:.1f} |" in table
    assert (out / "checkpoints.png").stat().st_size > 0
    assert (out / "models" / "demo-s0-average.pt").exists()
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["eval_seed"] == 3 and len(manifest["checkpoints"]) == 8
    assert [p.stat().st_mtime_ns for p in average] == average_stamps  # read back, not rerun
    # Run again: every rollout is read back, not rerun.
    cached = sorted((out / "rollouts").rglob("*.json"))
    stamps = [p.stat().st_mtime_ns for p in cached]
    again = _tool(*args, "--eval-seed", "3", "--run", *names)
    assert again.returncode == 0 and [p.stat().st_mtime_ns for p in cached] == stamps


def test_a_run_without_enough_kept_checkpoints_is_an_error(runs, tmp_path):
    done = _tool("--out", tmp_path / "x", "--last", "4", "--run", runs / "mlp-w-s0")
    assert done.returncode == 2 and "4 needed" in done.stderr
    assert not (tmp_path / "x").exists()
    missing = _tool("--out", tmp_path / "x", "--run", tmp_path / "absent")
    assert missing.returncode == 2 and "absent" in missing.stderr
