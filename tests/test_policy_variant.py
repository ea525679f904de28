"""tools/research/policy_variant.py: a chunked checkpoint with another ensembling decay."""

import hashlib

import pytest
import torch

from learning.runner import PolicyRunner
from tests.fixtures import CHUNKED_CHECKPOINT, LSTM_CHECKPOINT
from tools.research.policy_variant import main

pytestmark = pytest.mark.research  # a research tool's test: make test-research


def test_a_variant_keeps_the_weights_and_steps_with_the_new_decay(tmp_path, capsys):
    out = tmp_path / "v" / "m-0.5.pt"
    assert (
        main(["--policy", str(CHUNKED_CHECKPOINT), "--ensemble-decay", "-0.5", "--out", str(out)])
        == 0
    )
    original, variant = PolicyRunner.load(CHUNKED_CHECKPOINT), PolicyRunner.load(out)
    assert original.stepper.decay == 0.01 and variant.stepper.decay == -0.5
    for (name, a), (_, b) in zip(
        original.policy.state_dict().items(), variant.policy.state_dict().items(), strict=True
    ):
        assert torch.equal(a, b), name
    sha = hashlib.sha256(CHUNKED_CHECKPOINT.read_bytes()).hexdigest()
    assert variant.state["variant_of"]["sha256"] == sha
    # the same first command (one chunk covers step 0), a different second one
    import numpy as np

    frame = np.full((64, 64, 3), 90, np.uint8)
    cmds = []
    for runner in (original, variant):
        runner.reset()
        runner.observe(np.zeros(8), np.zeros(8), np.zeros(8))
        cmds.append([runner.act(frame), runner.act(frame)])
    np.testing.assert_array_equal(cmds[0][0], cmds[1][0])
    assert np.abs(cmds[0][1] - cmds[1][1]).max() > 1e-6


def test_a_variant_refuses_another_family_an_existing_file_and_a_bad_decay(tmp_path, capsys):
    out = tmp_path / "v.pt"
    assert main(["--policy", str(LSTM_CHECKPOINT), "--ensemble-decay", "0", "--out", str(out)]) == 2
    assert "chunked family" in capsys.readouterr().err and not out.exists()
    assert (
        main(["--policy", str(CHUNKED_CHECKPOINT), "--ensemble-decay", "nan", "--out", str(out)])
        == 2
    )
    assert "ensemble_decay" in capsys.readouterr().err and not out.exists()
    out.write_bytes(b"keep")
    assert (
        main(["--policy", str(CHUNKED_CHECKPOINT), "--ensemble-decay", "0", "--out", str(out)]) == 2
    )
    assert out.read_bytes() == b"keep" and "never overwrites" in capsys.readouterr().err
