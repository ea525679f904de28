"""Autonomous mode on the real arms (``bilateral-run --backend dynamixel --camera FILE``).

The loop of :func:`learning.autonomous.run_policy` with the arms behind
:class:`bilateral.dynamixel.backend.DynamixelArms` and the picture from a frame file
(:mod:`bilateral.frames`): every tick the follower's (theta, omega, tau^res) are filtered;
every 10 ticks the policy takes them and the newest frame, and its prediction, through the
CommandGuard, commands the follower for the next 10 ticks. The leader holds its start pose
under the safety layer (learning.follower_rig.GuardedLeaderHold), its servo faults recorded.
A camera that stops delivering new frames (5 policy steps) or a servo fault puts the follower
into its safe state; the run always ends with the shutdown sequence. Nothing observes the
object: the report has no outcome.
"""

from __future__ import annotations

import numpy as np

from bilateral.recorder import TICKS_PER_FRAME
from controllers.hybrid import unpack_response
from controllers.params import ControllerParams
from controllers.safety import CAMERA_STALLED
from learning.follower_rig import GuardedLeaderHold, follower_rig
from learning.runner import PolicyRunner
from robot_model import spec
from robot_model.timing import CONTROL_PERIOD_S

HOLD_S = 0.5


def run_policy_on_arms(policy, state: dict, arms, camera, stop=None, params=None) -> dict:
    """One rollout of ``policy`` on ``arms`` (opened and shut down here) with frames from
    ``camera`` (:class:`bilateral.frames.SharedFrameCamera`); the report."""
    from bilateral.frames import FrameError

    params = params or ControllerParams.preset("hardware")
    runner = PolicyRunner(policy, state)
    # The first inference allocates and compiles: seconds on some machines. Done before the
    # arms are opened, or the servos' Bus Watchdog (100 ms) would stop them mid-run.
    runner.reset()
    runner.observe(np.zeros(8), np.zeros(8), np.zeros(8))
    runner.act(np.zeros((64, 64, 3), np.uint8))
    arms.open()
    try:
        start = arms.read()
        rig = follower_rig(start, start[0], params)
        follower, guard = rig.follower, rig.guard
        leader = GuardedLeaderHold(start[0], params)  # holds where it stands, guarded
        runner.reset()
        frame = np.zeros((64, 64, 3), np.uint8)
        torque = np.zeros((2, spec.N_JOINTS))
        cmd = rig.hold_command()
        step, k, camera_error = 0, 0, None
        measured = start
        for k in range(runner.steps * TICKS_PER_FRAME):
            if stop is not None and stop():
                break
            if k:
                measured = arms.read()
            for arm, reason, joints in arms.take_faults():
                if arm == 1:
                    follower.safety.trip(0, reason, k, joints)
                else:
                    leader.trip(reason, k, joints)
            r = follower.observe(measured[1:])
            runner.observe(r.theta[0], r.omega[0], r.tau_res[0])  # filtered every tick
            if k % TICKS_PER_FRAME == 0 and not follower.safety.tripped[0]:
                try:
                    camera.read(frame)
                except FrameError as exc:
                    camera_error = str(exc)
                    follower.safety.trip(0, CAMERA_STALLED, k)
                else:
                    cmd = guard(*unpack_response(runner.act(frame)))
                    step += 1
            tau = follower.control(cmd[0][None], cmd[1][None], cmd[2][None])
            torque[1] = tau[0]
            torque[0] = leader.torque(measured[0])
            arms.write(torque)
        follower.safety.emergency_stop(k)
        for _ in range(int(np.ceil(HOLD_S / CONTROL_PERIOD_S))):
            measured = arms.read()
            follower.observe(measured[1:])
            torque[1] = follower.control(cmd[0][None], np.zeros((1, 8)), np.zeros((1, 8)))[0]
            torque[0] = leader.torque(measured[0])
            arms.write(torque)
    finally:
        arms.close()
    return {
        "backend": "dynamixel",
        "policy_steps": step,
        "duration_s": round((k + 1) * CONTROL_PERIOD_S, 3),
        "lifted": None,
        "placed": None,
        "guard_events": dict(guard.counts),
        "controller_events": {
            "counts": dict(follower.safety.counts),
            "events": [e.as_dict() for e in follower.safety.events],
        },
        "leader_events": {
            "counts": dict(leader.safety.counts),
            "events": [e.as_dict() for e in leader.safety.events],
        },
        "camera": {"error": camera_error, "last_sequence": camera.last_sequence},
        "arms": arms.report(),
    }
