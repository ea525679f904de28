"""Shared fixtures: headless rendering and a per-session Pinocchio model."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import pytest  # noqa: E402

from robot_model.dynamics import ArmDynamics  # noqa: E402


@pytest.fixture(scope="session")
def dyn() -> ArmDynamics:
    return ArmDynamics()


@pytest.fixture(scope="session")
def small_dataset(tmp_path_factory):
    """A real collected dataset: 1 training demonstration at positions 0 and 4, 1 validation
    demonstration at position 2 (3 episodes)."""
    from bilateral.collect import collect

    out = tmp_path_factory.mktemp("dataset")
    collect(out, [0.0, 4.0], 1, 0, seed=11, progress=False)
    collect(out, [2.0], 1, 1, seed=12, progress=False)
    return out
