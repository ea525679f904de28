"""robot_model.seeds: the one home of seed derivation reproduces the seeds of committed results
and gives independent streams."""

from pathlib import Path

import numpy as np

from robot_model import seeds
from tests.fixtures import rollout_seeds

ROOT = Path(__file__).resolve().parents[1]


def test_rollout_seeds_are_those_of_the_committed_evaluations():
    checked = 0
    for r in rollout_seeds():
        assert r["seed"] == seeds.rollout_seed(0, r["trial"], r["position"]), r["rollout"]
        checked += 1
    assert checked >= 55


def test_derived_seeds_do_not_collide_within_a_run():
    positions = np.round(np.arange(-0.5, 4.51, 0.5), 1)
    rollout = {seeds.rollout_seed(0, t, p) for t in range(5) for p in positions}
    assert len(rollout) == 5 * len(positions)
    episodes = {seeds.episode_seed(s, i) for s in range(3) for i in range(1000)}
    assert len(episodes) == 3000
    # Pixel noise: one generator per (step, frame); a run's frames number a few thousand.
    steps = [seeds.noise_seed(0, e, k) for e in range(3) for k in range(12)]
    frames = {seeds.frame_noise_seed(s, f) for s in steps for f in range(0, 5000, 7)}
    assert len(frames) == len(steps) * len(range(0, 5000, 7))
    assert all(0 <= f < 2**63 - 1 for f in frames)


def test_streams_are_reproducible_and_distinct():
    a = seeds.stream(3, 1, 2).random(4)
    np.testing.assert_array_equal(a, seeds.stream(3, 1, 2).random(4))
    assert not np.allclose(a, seeds.stream(3, 2, 1).random(4))
    # The training batch order of committed runs was drawn from default_rng([seed, epoch]).
    np.testing.assert_array_equal(
        seeds.stream(0, 7).permutation(50), np.random.default_rng([0, 7]).permutation(50)
    )
