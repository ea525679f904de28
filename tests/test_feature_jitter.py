"""tools/research/feature_jitter.py: the per-step jump of a policy's image feature on real
frames."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from learning.config import preset
from learning.models import Policy
from tools.research.feature_jitter import main, step_jumps

pytestmark = pytest.mark.research  # a research tool's test: make test-research


def test_a_still_image_gives_no_jump_and_a_moving_spot_does():
    torch.manual_seed(0)  # an untrained encoder: unseeded, its softmax can be too flat to move
    policy = Policy(preset("smoke", encoder="spatial-softmax").model).eval()
    still = np.full((5, 64, 64, 3), 90, np.uint8)
    assert step_jumps(policy, still).shape == (4,)
    assert np.all(step_jumps(policy, still) == 0.0)
    moving = still.copy()
    for t in range(5):  # a bright 8x8 spot that moves 12 px to the right every frame
        moving[t, 28:36, 4 + 12 * t : 12 + 12 * t] = 255
    jumps = step_jumps(policy, moving)
    assert np.all(jumps > 1e-4)


def test_a_missing_run_is_a_clear_error(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        main([str(tmp_path), "--runs", "ss-w-s0"])
    assert exc.value.code == 2 and "no rollout .npz" in capsys.readouterr().err
