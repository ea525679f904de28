"""``bilateral-replay --backend dynamixel``: the recorded leader response commands the real
follower, tick by tick, exactly as in the simulated replay (bilateral.replay); the real leader
gets zero current (limp). Refused unless the follower starts within ``START_TOLERANCE_RAD`` of
the recorded start pose on every joint: the replay's first command must not be a leap."""

from __future__ import annotations

import math

import numpy as np

from bilateral.replay import ReplayResult, _params, compare
from bilateral.storage import Episode, EpisodeError
from controllers.hybrid import HybridController
from robot_model import spec
from robot_model.dynamics import ArmDynamics
from robot_model.timing import CONTROL_PERIOD_S

START_TOLERANCE_RAD = 0.1
HOLD_S = 0.5


def replay_on_arms(ep: Episode, arms, path="episode", stop=None) -> ReplayResult | None:
    """Replay ``ep`` on the follower of ``arms`` (opened and shut down here); None if
    ``stop()`` became true. The outcome is not observed (``lifted`` None)."""
    from bilateral.dynamixel.backend import DynamixelError

    params = _params(ep, path)
    arms.open()
    follower = HybridController(params, n_arms=1, dynamics=[ArmDynamics()])
    torque = np.zeros((2, spec.N_JOINTS))
    try:
        start = arms.read()[1]
        off = np.abs(start - ep.theta[0, 1])
        off[spec.LOCKED_JOINT] = 0.0
        if off.max() > START_TOLERANCE_RAD:
            j = int(off.argmax())
            raise DynamixelError(
                f"follower joint {j} ({spec.JOINT_LABELS[j]}) is {off[j]:.3f} rad from the "
                f"recorded start (at most {START_TOLERANCE_RAD}): move it there first"
            )
        follower.reset(start[None])
        n = ep.n_samples
        theta, tau_res = np.zeros((n, 8)), np.zeros((n, 8))
        for k in range(n):
            if stop is not None and stop():
                return None
            measured = arms.read() if k else start[None].repeat(2, 0)
            for arm, reason, joints in arms.take_faults():
                if arm == 1:
                    follower.safety.trip(0, reason, k, joints)
            follower.observe(measured[1:])
            theta[k] = follower.theta[0]
            torque[1] = follower.control(
                ep.theta[k, 0][None], ep.omega[k, 0][None], ep.tau_res[k, 0][None]
            )[0]
            tau_res[k] = follower.tau_res[0]
            arms.write(torque)
        follower.safety.emergency_stop(n)  # hold the last pose, then torque off
        for _ in range(int(math.ceil(HOLD_S / CONTROL_PERIOD_S))):
            follower.observe(arms.read()[1:])
            torque[1] = follower.control(ep.theta[-1, 0][None], np.zeros((1, 8)), np.zeros((1, 8)))[
                0
            ]
            arms.write(torque)
    finally:
        arms.close()
    if not np.all(np.isfinite(theta)):
        raise EpisodeError(path, "theta", "the replay read non-finite angles")
    return compare(ep, path, theta, tau_res, None, None, follower.safety)
