"""Seed derivation, in one place: every random stream of collection, training, evaluation and
the plant mismatch is derived here from a user-given seed.

=========================  =================================  ===================================
stream                     derived from                       recorded in
=========================  =================================  ===================================
demonstration i            ``episode_seed(seed, index)``      the episode's ``attrs["seed"]``
evaluation rollout         ``rollout_seed(seed, trial, p)``   the rollout's ``"seed"``
operator check (tool)      ``operator_trial_seed(...)``       tools/operator_success.py's output
training batch order       ``stream(seed, epoch)``            (the run's config: seed)
training windows / shifts  ``stream(seed, epoch, step, 7)``
training input noise       ``noise_seed(seed, epoch, step)``  (a torch generator's seed)
training pixel noise       ``frame_noise_seed(noise_seed,
                           frame)``
plant mismatch             ``stream(seed)``, torque noise
                           ``mismatch_noise_seed(seed)``
=========================  =================================  ===================================

``stream`` is NumPy's ``SeedSequence`` (statistically independent streams for distinct key
tuples). The integer formulas predate this module and are kept exactly: every committed
dataset, checkpoint and rollout was produced with them, and ``bilateral-eval --seed 0`` must
keep giving the committed tables. Their inputs never collide within one run (episode indices
and trials are < 1000 per seed, positions are multiples of 0.1); moving them to
``SeedSequence`` would regenerate every result and is left to the next full re-run.
"""

from __future__ import annotations

import numpy as np

_PRIME = 1_000_003  # spaces the streams of consecutive user seeds apart


def stream(seed: int, *keys: int) -> np.random.Generator:
    """An independent generator for ``(seed, *keys)`` (``numpy.random.SeedSequence``)."""
    return np.random.default_rng(np.random.SeedSequence([int(seed), *map(int, keys)]))


def episode_seed(seed: int, index: int) -> int:
    """The seed of the demonstration numbered ``index`` of a collection run with ``seed``."""
    return int(seed) * _PRIME + int(index)


def rollout_seed(seed: int, trial: int, position: float) -> int:
    """The perturbation seed of trial ``trial`` at grid ``position`` of an evaluation."""
    return int(seed) * _PRIME + 1000 * int(trial) + int(10 * position) + 77


def wipe_trial_seed(seed: int, height_index: int, trial: int) -> int:
    """The seed of trial ``trial`` at height ``height_index`` (sim.wipe.height_index) of a force
    task's evaluation run with ``seed``: 50,000 + 20,000 seed + 100 index + trial. Seed 0 is
    the evaluation of results/, seed 1 the closed-loop validation; both apart from every
    demonstration's seed (:func:`episode_seed`) of collection seeds 0 and 1."""
    return 50_000 + 20_000 * int(seed) + 100 * int(height_index) + int(trial)


def operator_trial_seed(seed: int, trial: int, position: float) -> int:
    """The seed of trial ``trial`` at ``position`` of ``tools/operator_success.py``."""
    return int(seed) * _PRIME + 7919 * int(trial) + int(round(10 * position)) + 50


def noise_seed(seed: int, epoch: int, step: int) -> int:
    """The seed of the training input noise of ``(epoch, step)`` (a torch generator)."""
    return int(seed) * _PRIME + int(epoch) * 10_007 + int(step)


def frame_noise_seed(step_seed: int, frame: int) -> int:
    """The seed of training pixel noise on frame ``frame`` at the step whose
    :func:`noise_seed` is ``step_seed`` (a torch generator; below 2**63)."""
    return (int(step_seed) * 1_000_003 + int(frame) + 1) % (2**63 - 1)


def mismatch_noise_seed(seed: int) -> int:
    """The seed of the plant mismatch's torque noise (its parameters use ``stream(seed)``)."""
    return int(seed) + 1
