"""Policy families (learning/families.py): the registry, checkpoints of every family through
one door, committed LSTM checkpoints unchanged, bit-reproducible training, and a family
registered from outside the package (docs/examples/linear_family.py) run by the commands."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from learning.config import Config, ConfigError, preset
from learning.families import config_from_dict, family_names, get_family
from learning.runner import PolicyRunner, policy_from_checkpoint

ROOT = Path(__file__).resolve().parents[1]


def test_registry_knows_the_built_in_families_and_names_them_in_errors():
    assert {"lstm", "chunked"} <= set(family_names())
    assert get_family("lstm").attribution and not get_family("chunked").attribution
    with pytest.raises(KeyError, match="registered: .*chunked.*lstm"):
        get_family("diffusion")
    with pytest.raises(ConfigError, match="family: unknown policy family 'diffusion'"):
        config_from_dict({"family": "diffusion", "model": {}})


def test_config_round_trips_per_family_and_the_lstm_writes_no_family_key(tmp_path):
    lstm = preset("smoke")
    assert "family" not in lstm.to_dict()  # checkpoints before families read back unchanged
    assert config_from_dict(lstm.to_dict()) == lstm
    chunked = get_family("chunked").preset("smoke", "spatial-softmax", False)
    data = chunked.to_dict()
    assert data["family"] == "chunked" and data["model"]["image_entry"] == "first"
    assert config_from_dict(json.loads(json.dumps(data))) == chunked
    with pytest.raises(ConfigError, match="family 'chunked'"):
        Config.from_dict(data)  # the lstm's classes refuse another family's configuration
    toml = tmp_path / "c.toml"
    toml.write_text('family = "chunked"\n[model]\nchunk = 7\n')
    assert chunked.overridden(toml).model.chunk == 7
    with pytest.raises(ConfigError, match="pass --family chunked"):
        lstm.overridden(toml)


def test_committed_lstm_checkpoints_give_the_commands_they_gave_before_families():
    """Commands of a committed checkpoint (no ``family`` key) on fixed inputs, recorded with
    the code before the family registry existed (tests/data): bit for bit the same. (The file
    also holds a CNN+MLP checkpoint's commands; that checkpoint is no longer a fixture.)"""
    from tests.fixtures import LSTM_CHECKPOINT

    golden = np.load(ROOT / "tests" / "data" / "lstm_commands_before_families.npz")
    for name, path in (("ss-wo-s1", LSTM_CHECKPOINT),):
        runner = PolicyRunner.load(path)
        assert "family" not in runner.state and runner.family.name == "lstm"
        runner.reset()
        commands = []
        for q, frame in zip(golden["joints"], golden["frames"], strict=True):
            runner.observe(q[:8], q[8:16], q[16:])
            commands.append(runner.act(frame))
        np.testing.assert_array_equal(np.array(commands), golden[name])


def test_checkpoint_with_an_unknown_family_is_refused_with_its_path(tmp_path):
    from learning.checkpoint import CheckpointError
    from tests.fixtures import LSTM_CHECKPOINT

    state = torch.load(LSTM_CHECKPOINT, weights_only=False)
    state["family"] = "diffusion"
    torch.save(state, tmp_path / "odd.pt")
    with pytest.raises(CheckpointError, match=r"odd\.pt: config: family: unknown policy family"):
        policy_from_checkpoint(tmp_path / "odd.pt")


def test_gather_rows_backward_is_deterministic():
    """The image features of a batch's unique frames are spread to its steps with
    index_select (learning.models.gather_rows): its backward sums duplicates in a fixed order,
    where advanced indexing's (index_put_ with accumulate) uses atomics across threads."""
    from learning.models import gather_rows

    index = torch.randint(0, 64, (200_000,), generator=torch.Generator().manual_seed(0))
    weights = torch.randn(200_000, 32, generator=torch.Generator().manual_seed(1))
    grads = []
    for _ in range(4):
        table = torch.randn(64, 32, generator=torch.Generator().manual_seed(2)).requires_grad_()
        (gather_rows(table, index) * weights).sum().backward()
        grads.append(table.grad.clone())
    assert all(torch.equal(g, grads[0]) for g in grads[1:])


@pytest.mark.parametrize("family", ["lstm", "chunked"])
def test_training_twice_gives_bit_identical_weights(small_dataset, tmp_path, family):
    """Two fresh ``bilateral-train`` processes, same seed and thread count: the same bytes."""
    env = {**os.environ, "OMP_NUM_THREADS": "2"}
    weights = []
    for run in ("a", "b"):
        cmd = [sys.executable, "-m", "learning.train", "--family", family, "--preset", "smoke"]
        cmd += ["--data", str(small_dataset), "--out", str(tmp_path / run), "--no-progress"]
        cmd += ["--epochs", "3"]
        subprocess.run(cmd, check=True, cwd=ROOT, env=env, capture_output=True)
        state = torch.load(tmp_path / run / "last.pt", weights_only=False)
        weights.append(state["model"])
        assert state.get("family", "lstm") == family
    assert weights[0].keys() == weights[1].keys()
    for key in weights[0]:
        assert torch.equal(weights[0][key], weights[1][key]), key


def test_a_family_registered_outside_the_package_runs_through_the_commands(small_dataset, tmp_path):
    """docs/examples/linear_family.py, named by BILATERAL_POLICY_FAMILIES: bilateral-train
    trains it, bilateral-eval (spawned workers) labels and rolls it out, the runner steps it;
    bilateral-attribution refuses it (it reads LSTM layers)."""
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(ROOT / "docs" / "examples"), str(ROOT)]),
        "BILATERAL_POLICY_FAMILIES": "linear_family",
    }

    def cli(module, *args):
        return subprocess.run(
            [sys.executable, "-m", module, *map(str, args)],
            cwd=ROOT, env=env, capture_output=True, text=True,
        )  # fmt: skip

    run = tmp_path / "run"
    train = cli("learning.train", "--family", "linear", "--preset", "default", "--data",
                small_dataset, "--out", run, "--no-progress")  # fmt: skip
    assert train.returncode == 0, train.stderr
    state = torch.load(run / "best.pt", weights_only=False)
    assert state["family"] == "linear" and state["config"]["model"] == {"ridge": 1e-3}
    evaluation = cli("learning.evaluate", "--policy", run / "best.pt", "--positions", "2",
                     "--trials", "1", "--out", tmp_path / "eval", "--workers", "1",
                     "--no-progress")  # fmt: skip
    assert evaluation.returncode == 0, evaluation.stderr
    table = json.loads((tmp_path / "eval" / "success.json").read_text())
    assert "linear (8x8 thumbnail)" in json.dumps(table)
    rollout = np.load(tmp_path / "eval" / "rollouts" / "model0" / "p+2.0_t0.npz")
    assert np.all(np.isfinite(rollout["predictions"])) and rollout["predictions"].std(0).max() > 0
    attribution = cli("learning.attribution", "--policy", run / "best.pt", "--rollouts",
                      tmp_path / "eval" / "rollouts", "--out", tmp_path / "attr")  # fmt: skip
    assert attribution.returncode == 2 and "'lstm' family only" in attribution.stderr
    unknown = cli("learning.train", "--family", "linear", "--preset", "cpu", "--data",
                  small_dataset, "--out", tmp_path / "r2")  # fmt: skip
    assert unknown.returncode == 2 and "not a preset of the linear family" in unknown.stderr
