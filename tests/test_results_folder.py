"""tools/research/results_folder.py, the stages of a pre-registered results folder, in a scratch git
repository: the pre-registration and the rollout-free figures must be committed before the
stages that come after them, the snapshot keeps exactly what an exact resume needs and a
restore puts it back, and the tail average is the mean of exactly the tail checkpoints (real
checkpoints through the real bilateral-average)."""

import subprocess
import sys

import pytest
import torch

from learning.checkpoint import load_checkpoint, save_checkpoint
from learning.config import preset
from learning.models import Policy
from tools.research.experiment.folder import Folder, main, restore, snapshot

pytestmark = pytest.mark.research  # a research tool's test: make test-research

ARGS = ["--folder", "results/wo_test", "--variant", "mlp-wo", "--seeds", "16", "17"]
ARGS += ["--epochs", "600"]


def _git(*args: str) -> None:
    subprocess.run(["git", *args], check=True, capture_output=True)


@pytest.fixture
def repo(tmp_path, monkeypatch):
    """A scratch repository with an uncommitted results/wo_test/README.md, as the cwd."""
    monkeypatch.chdir(tmp_path)
    _git("init", "-q")
    _git("config", "user.email", "t@example.org")
    _git("config", "user.name", "test")
    (tmp_path / "results" / "wo_test").mkdir(parents=True)
    (tmp_path / "results" / "wo_test" / "README.md").write_text("# pre-registration\n")
    return tmp_path


def _commit(*paths: str) -> None:
    _git("add", *paths)
    _git("commit", "-qm", "commit")


def _checkpoint(path, epoch: int) -> None:
    """A smoke-size policy whose every float weight is ``epoch`` (same run metadata)."""
    config = preset("smoke", encoder="mlp")
    policy = Policy(config.model)
    with torch.no_grad():
        for parameter in policy.parameters():
            parameter.fill_(float(epoch))
    norm = {k: getattr(policy, k).tolist() for k in ("in_mean", "in_std", "out_mean", "out_std")}
    path.parent.mkdir(parents=True, exist_ok=True)
    save_checkpoint(path, policy, None, config, epoch, {"seq_len": 40, "normalisation": norm})


def test_train_is_refused_until_the_pre_registration_is_committed(repo, capsys):
    assert main(["train", *ARGS, "--dry-run"]) == 2
    assert "results/wo_test/README.md is not committed" in capsys.readouterr().err
    _commit("results/wo_test/README.md")
    assert main(["train", *ARGS, "--dry-run"]) == 0
    command = next(line for line in capsys.readouterr().out.splitlines() if line[:2] == "+ ")
    expected = (
        "tools/research/reproduce_table1.py --out runs/wo_test --data runs/table1_flow/data "
        "--recipe recon_800 --variants mlp-wo --seeds 16 17 --parallel 2 --threads 1 "
        "--stages train --no-progress"
    )
    assert command == f"+ {sys.executable} {expected}"


def test_snapshot_keeps_the_resume_files_and_the_tail_and_restore_puts_them_back(repo):
    folder = Folder(repo / "results" / "wo_test", "mlp-wo", (16,), 600, runs_out=repo / "out")
    run = folder.run_dir(16)
    run.mkdir(parents=True)
    names = ["last.pt", "log.csv", "train.log", "epoch_0100.pt", "epoch_0550.pt"]
    names += [f"epoch_{e:04d}.pt" for e in range(560, 601, 10)]
    for name in names:
        (run / name).write_text(name)
    snapshot(folder, dry_run=False)
    saved = folder.folder / "resume" / "mlp-wo-s16"
    kept = sorted(p.name for p in saved.iterdir())
    assert kept == sorted(set(names) - {"epoch_0100.pt", "epoch_0550.pt"})
    assert not saved.with_name("mlp-wo-s16.new").exists()
    # A second snapshot replaces the first whole: a file gone from the run is gone from it.
    (run / "epoch_0600.pt").unlink()
    (run / "last.pt").write_text("newer")
    snapshot(folder, dry_run=False)
    assert not (saved / "epoch_0600.pt").exists()
    assert (saved / "last.pt").read_text() == "newer"
    # A run with its last.pt is left alone; one without is restored from the snapshot.
    assert restore(folder, dry_run=False) == []
    for item in run.iterdir():
        item.unlink()
    assert restore(folder, dry_run=False) == [run]
    assert (run / "last.pt").read_text() == "newer"
    assert sorted(p.name for p in run.iterdir()) == sorted(p.name for p in saved.iterdir())


def test_average_is_the_mean_of_exactly_the_tail_checkpoints(repo, capsys):
    args = ["--folder", "results/wo_test", "--variant", "mlp-wo", "--seeds", "3"]
    args += ["--epochs", "60", "--runs-out", "out"]
    run = repo / "out" / "runs" / "mlp-wo-s3"
    for epoch in range(10, 61, 10):  # 10 is outside the tail of 40 epochs every 10
        _checkpoint(run / f"epoch_{epoch:04d}.pt", epoch)
    (run / "epoch_0040.pt").unlink()
    assert main(["average", *args]) == 2
    assert "out/runs/mlp-wo-s3/epoch_0040.pt" in capsys.readouterr().err
    _checkpoint(run / "epoch_0040.pt", 40)
    ratio = repo / "results" / "wo_test" / "object_ratio" / "prediction_e60.json"
    ratio.parent.mkdir(parents=True)
    ratio.write_text("{}")  # kept as it is: the tool does not recompute what exists
    assert main(["average", *args]) == 0
    averaged = load_checkpoint(repo / "results" / "wo_test" / "models" / "mlp-wo-s3-e60.pt")
    assert [s["epoch"] for s in averaged["averaged_from"]] == [20, 30, 40, 50, 60]
    weights = dict(Policy(preset("smoke", encoder="mlp").model).named_parameters())
    assert weights
    for name in weights:
        value = averaged["model"][name]
        assert torch.allclose(value, torch.full_like(value, 40.0)), name
    assert ratio.read_text() == "{}"


def test_eval_is_refused_until_the_models_and_object_ratio_are_committed(repo, capsys):
    assert main(["eval", *ARGS, "--dry-run"]) == 2
    assert "mlp-wo-s16-e600.pt missing" in capsys.readouterr().err
    models = repo / "results" / "wo_test" / "models"
    models.mkdir()
    for seed in (16, 17):
        (models / f"mlp-wo-s{seed}-e600.pt").write_text("x")
    ratio = repo / "results" / "wo_test" / "object_ratio" / "prediction_e600.json"
    ratio.parent.mkdir()
    ratio.write_text("{}")
    _commit("results/wo_test/models")
    assert main(["eval", *ARGS, "--dry-run"]) == 2
    assert "prediction_e600.json is not committed" in capsys.readouterr().err
    _commit("results/wo_test/object_ratio")
    assert main(["eval", *ARGS, "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert "--policy results/wo_test/models/mlp-wo-s16-e600.pt" in out
    assert "--seed 0 --trials 5" in out
    assert "--out results/wo_test/table1_e600\n" in out
    assert "reach_error/e600 --force" in out
    # Another evaluation seed writes beside the seed-0 table, never over it.
    assert main(["eval", *ARGS, "--eval-seed", "3", "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert "--seed 3 --trials 5" in out and "--out results/wo_test/table1_e600_eval3\n" in out
    assert "failure_classes_e600_eval3.json" in out and "reach_error/e600_eval3 --force" in out


@pytest.mark.parametrize(
    "change, message",
    [
        (["--variant", "mlp"], "--variant mlp: expected"),
        (["--folder", "elsewhere/wo_test"], "expected results/NAME"),
        (["--seeds", "16", "16"], "each seed once"),
        (["--tail", "45"], "tail a multiple of every"),
        (["--folder", "results/absent"], "results/absent does not exist"),
    ],
)
def test_bad_flags_are_clear_errors_with_exit_2(repo, capsys, change, message):
    assert main(["snapshot", *ARGS, *change, "--dry-run"]) == 2
    assert message in capsys.readouterr().err


def test_validate_and_logs_name_the_runs_they_need(repo, capsys):
    assert main(["validate", *ARGS, "--dry-run"]) == 2
    assert "mlp-wo-s16-e600.pt missing: run the average stage first" in capsys.readouterr().err
    assert main(["logs", *ARGS]) == 2
    assert "runs/wo_test/runs/mlp-wo-s16/log.csv missing" in capsys.readouterr().err
    for seed in (16, 17):
        run = repo / "runs" / "wo_test" / "runs" / f"mlp-wo-s{seed}"
        run.mkdir(parents=True)
        (run / "log.csv").write_text(f"epoch\n{seed}\n")
        (run / "train.log").write_text(f"seed {seed}\n")
    assert main(["logs", *ARGS]) == 0
    logs = repo / "results" / "wo_test" / "train_logs"
    assert sorted(p.name for p in logs.iterdir()) == [
        "mlp-wo-s16-log.csv", "mlp-wo-s16-train.log", "mlp-wo-s17-log.csv", "mlp-wo-s17-train.log"
    ]  # fmt: skip
    assert (logs / "mlp-wo-s17-log.csv").read_text() == "epoch\n17\n"
