"""Shared fixtures: headless rendering and a per-session Pinocchio model."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import pytest  # noqa: E402

from robot_model.dynamics import ArmDynamics  # noqa: E402


@pytest.fixture(scope="session")
def dyn() -> ArmDynamics:
    return ArmDynamics()
