"""tools/research/keypoints.py: where a spatial-softmax policy's keypoints sit and what they
follow."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from learning.config import preset
from learning.dataset import build_training_set
from learning.models import Policy
from learning.train import Trainer
from tools.research.keypoints import KEYPOINTS, encode_keypoints, keypoint_table, main

pytestmark = pytest.mark.research  # a research tool's test: make test-research


def test_the_table_tells_an_object_keypoint_from_an_arm_keypoint():
    """Keypoint 0 sits on the object (its first-frame x moves 0.1 per grid unit, then it stays);
    keypoint 1 rides the arm (the same start everywhere, then a sweep); the rest are still."""
    positions = [0.0, 1.0, 2.0, 3.0, 4.0]
    tracks = []
    for p in positions:
        track = np.zeros((50, KEYPOINTS, 2))
        track[:, 0, 0] = -0.2 + 0.1 * p
        track[:, 1, 1] = np.linspace(-0.5, 0.5, 50)
        track[25, 2, 0] = 0.8  # one flip of keypoint 2 and back
        tracks.append(track)
    rows = keypoint_table(tracks, positions)
    assert rows[0]["object_slope"] == pytest.approx(0.1)
    assert rows[0]["object_slope_xy"] == pytest.approx([0.1, 0.0])
    assert rows[0]["motion"] == pytest.approx(0.0, abs=1e-12)
    assert rows[1]["object_slope"] == pytest.approx(0.0, abs=1e-12)
    assert rows[1]["motion"] == pytest.approx(np.linspace(-0.5, 0.5, 50).std())
    assert rows[2]["jump_p99"] > 0.5 and rows[3]["jump_p99"] == 0.0
    with pytest.raises(ValueError, match="one track per position"):
        keypoint_table(tracks, positions[:2])


def test_keypoints_are_the_encoders_x_and_y_features():
    policy = Policy(preset("smoke", encoder="spatial-softmax").model).eval()
    frames = np.random.default_rng(0).integers(0, 256, (4, 64, 64, 3), dtype=np.uint8)
    tracks = encode_keypoints(policy, frames)
    with torch.no_grad():
        z = policy.encode(torch.from_numpy(frames)).numpy()
    assert tracks.shape == (4, KEYPOINTS, 2)
    np.testing.assert_array_equal(tracks[:, :, 0], z[:, :KEYPOINTS])
    np.testing.assert_array_equal(tracks[:, :, 1], z[:, KEYPOINTS:])


def test_the_command_on_a_trained_checkpoint_and_its_errors(small_dataset, tmp_path, capsys):
    data = build_training_set(small_dataset)
    run = tmp_path / "ss"
    run.mkdir()
    Trainer(preset("smoke", "spatial-softmax"), data, run, torch.device("cpu")).run(
        epochs=1, progress=False
    )
    out = tmp_path / "kp" / "ss"
    assert (
        main(["--policy", str(run / "last.pt"), "--data", str(small_dataset), "--out", str(out)])
        == 0
    )
    report = json.loads(out.with_suffix(".json").read_text())
    assert [r["keypoint"] for r in report["keypoints"]] == list(range(KEYPOINTS))
    assert out.with_suffix(".png").stat().st_size > 0
    assert "| keypoint | object slope |" in out.with_suffix(".md").read_text()
    before = out.with_suffix(".md").read_text()
    with pytest.raises(SystemExit) as exc:  # never overwrites without --force
        main(["--policy", str(run / "last.pt"), "--data", str(small_dataset), "--out", str(out)])
    assert exc.value.code == 2 and "exist" in capsys.readouterr().err
    assert out.with_suffix(".md").read_text() == before
    mlp = tmp_path / "mlp"
    mlp.mkdir()
    Trainer(preset("smoke", "mlp"), data, mlp, torch.device("cpu")).run(epochs=1, progress=False)
    with pytest.raises(SystemExit) as exc:
        main(
            [
                "--policy",
                str(mlp / "last.pt"),
                "--data",
                str(small_dataset),
                "--out",
                str(tmp_path / "m"),
            ]
        )
    assert exc.value.code == 2 and "spatial-softmax" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        main(
            [
                "--policy",
                str(run / "last.pt"),
                "--data",
                str(tmp_path),
                "--out",
                str(tmp_path / "e"),
            ]
        )
    assert exc.value.code == 2 and "no episodes" in capsys.readouterr().err
