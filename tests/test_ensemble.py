"""Prediction ensembles (learning/ensemble.py): the mean of the members' commands, each member
with its own LSTM state, in the runner, in real rollouts and through bilateral-eval."""

import json

import numpy as np
import pytest
import torch

from learning.checkpoint import CheckpointError, save_checkpoint
from learning.config import preset
from learning.ensemble import policy_digest, policy_state
from learning.models import Policy
from learning.runner import PolicyRunner, load_policy

SEQ_LEN = 40  # 0.8 s rollouts: the tests check equalities, not the task


def _member(path, seed: int, encoder: str = "mlp", seq_len: int = SEQ_LEN) -> None:
    """A checkpoint of a randomly initialised smoke-size policy, with its own normalisation."""
    torch.manual_seed(seed)
    config = preset("smoke", encoder=encoder)
    policy = Policy(config.model)
    g = torch.Generator().manual_seed(100 + seed)
    policy.in_mean.copy_(torch.randn(24, generator=g) * 0.1)
    policy.in_std.copy_(torch.rand(24, generator=g) + 0.5)
    policy.out_mean.copy_(torch.randn(24, generator=g) * 0.1)
    policy.out_std.copy_(torch.rand(24, generator=g) * 0.2 + 0.05)
    norm = {k: getattr(policy, k).tolist() for k in ("in_mean", "in_std", "out_mean", "out_std")}
    extra = {"seq_len": seq_len, "normalisation": norm, "builder": {"lowpass_hz": 10.0}}
    save_checkpoint(path, policy, None, config, 0, extra)


def _ensemble_file(path, members) -> None:
    path.write_text("members = [" + ", ".join(f'"{m}"' for m in members) + "]\n")


def _inputs(steps: int = 6, seed: int = 0):
    rng = np.random.default_rng(seed)
    joints = rng.normal(0.0, 0.3, (steps, 24))
    frames = rng.integers(0, 256, (steps, 64, 64, 3), dtype=np.uint8)
    return joints, frames


def _drive(runner: PolicyRunner, joints, frames) -> np.ndarray:
    runner.reset()
    out = []
    for q, frame in zip(joints, frames, strict=True):
        runner.observe(q[:8], q[8:16], q[16:])
        out.append(runner.act(frame))
    return np.array(out)


@pytest.mark.parametrize("image_lowpass_hz", [0.0, 5.0])
@pytest.mark.parametrize("encoder", ["mlp", "spatial-softmax"])
def test_ensemble_command_is_the_mean_of_its_members_run_alone(tmp_path, encoder, image_lowpass_hz):
    """Over several steps (the LSTM state matters), the ensemble's command equals the mean of
    the two members' commands when each runs alone, with and without the run-time image filter
    (the members' image features travel side by side and are split back)."""
    for seed in (1, 2):
        _member(tmp_path / f"m{seed}.pt", seed, encoder)
    _ensemble_file(tmp_path / "e.toml", ["m1.pt", "m2.pt"])
    joints, frames = _inputs()
    alone = [
        _drive(PolicyRunner(*load_policy(tmp_path / f"m{s}.pt"), image_lowpass_hz), joints, frames)
        for s in (1, 2)
    ]
    together = _drive(
        PolicyRunner(*load_policy(tmp_path / "e.toml"), image_lowpass_hz), joints, frames
    )
    np.testing.assert_allclose(together, (alone[0] + alone[1]) / 2, rtol=1e-5, atol=1e-6)
    for a in alone:  # the members differ, so the mean is neither of them
        assert np.abs(together - a).max() > 1e-3


def test_one_member_and_a_repeated_member_equal_the_checkpoint(tmp_path):
    _member(tmp_path / "m.pt", 3)
    _ensemble_file(tmp_path / "one.toml", ["m.pt"])
    _ensemble_file(tmp_path / "twice.toml", ["m.pt", "m.pt"])
    joints, frames = _inputs(seed=1)
    alone = _drive(PolicyRunner(*load_policy(tmp_path / "m.pt")), joints, frames)
    for name in ("one.toml", "twice.toml"):
        np.testing.assert_array_equal(
            _drive(PolicyRunner(*load_policy(tmp_path / name)), joints, frames), alone
        )


def test_real_rollouts_and_bilateral_eval_take_an_ensemble(tmp_path, capsys):
    """bilateral-eval on a checkpoint and on an ensemble of that checkpoint twice: the same
    MuJoCo rollout bit for bit; the row says "ensemble of 2"; --resume reads the ensemble's
    rollout back until a member's bytes change."""
    from learning import evaluate

    _member(tmp_path / "m.pt", 4)
    _ensemble_file(tmp_path / "twice.toml", ["m.pt", "m.pt"])
    out = tmp_path / "eval"
    args = ["--policy", str(tmp_path / "m.pt"), str(tmp_path / "twice.toml")]
    args += ["--positions", "2", "--trials", "1", "--out", str(out), "--no-progress", "--resume"]
    assert evaluate.main(args) == 0
    single, twice = (np.load(out / "rollouts" / m / "p+2.0_t0.npz") for m in ("model0", "model1"))
    assert single["features"].shape[0] == SEQ_LEN
    for key in ("features", "predictions", "frames"):
        np.testing.assert_array_equal(single[key], twice[key])
    table = json.loads((out / "success.json").read_text())
    labels = [m["label"]["encoder"] for m in table["models"].values()]
    assert labels == ["CNN + MLP", "CNN + MLP (ensemble of 2)"]
    assert "ensemble of 2" in (out / "success.md").read_text()

    row = out / "rollouts" / "model1" / "p+2.0_t0.json"
    stamp = json.loads(row.read_text())["checkpoint_sha256"]
    assert stamp == policy_digest(tmp_path / "twice.toml")
    mtime = row.stat().st_mtime_ns
    assert evaluate.main(args) == 0
    assert row.stat().st_mtime_ns == mtime  # read back, not run again
    _member(tmp_path / "m.pt", 5)  # a member changes: its ensemble's digest changes
    assert policy_digest(tmp_path / "twice.toml") != stamp
    assert evaluate.main(args) == 0
    assert json.loads(row.read_text())["checkpoint_sha256"] == policy_digest(
        tmp_path / "twice.toml"
    )
    capsys.readouterr()


@pytest.mark.parametrize(
    "text, message",
    [
        ("members = [", "not a TOML ensemble file"),
        ("members = []", "'members' must be a non-empty list"),
        ('members = "m.pt"', "'members' must be a non-empty list"),
        ('members = ["m.pt"]\nweights = [1.0]', "unknown key"),
        ('members = ["other.toml"]', "is an ensemble file"),
        ('members = ["absent.pt"]', "no such checkpoint"),
        ('members = ["m.pt", "short.pt"]', "seq_len"),
    ],
)
def test_bad_ensemble_files_are_clear_errors(tmp_path, capsys, text, message):
    """Each bad file is a CheckpointError naming the file and what was wrong; bilateral-eval
    exits 2 with it and writes no table."""
    from learning import evaluate

    _member(tmp_path / "m.pt", 6)
    _member(tmp_path / "short.pt", 7, seq_len=SEQ_LEN - 1)
    bad = tmp_path / "bad.toml"
    bad.write_text(text + "\n")
    with pytest.raises(CheckpointError, match=message) as info:
        policy_state(bad)
    assert str(bad) in str(info.value)
    out = tmp_path / "eval"
    args = ["--policy", str(bad), "--positions", "2", "--trials", "1", "--out", str(out)]
    assert evaluate.main([*args, "--no-progress"]) == 2
    assert message in capsys.readouterr().err
    assert not (out / "success.json").exists()
    with pytest.raises(CheckpointError, match="no such ensemble file"):
        policy_state(tmp_path / "absent.toml")


def test_bilateral_run_refuses_a_bad_ensemble_with_exit_2(tmp_path, capsys):
    from learning import autonomous

    bad = tmp_path / "bad.toml"
    bad.write_text('members = ["absent.pt"]\n')
    assert autonomous.main(["--policy", str(bad), "--position", "2"]) == 2
    err = capsys.readouterr().err
    assert str(bad) in err and "no such checkpoint" in err


def test_a_written_ensemble_file_names_its_members_relative_to_itself(tmp_path):
    """ensemble_text: members relative to the file's folder (quoted safely), so the folder can
    be moved; the moved file still loads the same members."""
    import shutil

    from learning.ensemble import ensemble_members, ensemble_text

    models = tmp_path / "exp" / "models"
    models.mkdir(parents=True)
    odd = tmp_path / "exp" / 'we"ird\\dir'
    odd.mkdir()
    members = [models / "a.pt", odd / "b.pt"]
    for k, m in enumerate(members):
        _member(m, k)
    file = tmp_path / "exp" / "ensembles" / "x2.toml"
    file.parent.mkdir()
    text = ensemble_text(file, members, "two members\nsecond line")
    assert text.startswith("# two members\n# second line\nmembers = [\n")
    assert '"../models/a.pt"' in text
    file.write_text(text)
    assert [m.resolve() for m in ensemble_members(file)] == [m.resolve() for m in members]
    shutil.move(tmp_path / "exp", tmp_path / "moved")
    moved = tmp_path / "moved" / "ensembles" / "x2.toml"
    assert [m.name for m in ensemble_members(moved)] == ["a.pt", "b.pt"]
    policy, state = load_policy(moved)
    assert len(policy.members) == 2 and len(state["ensemble"]) == 2
