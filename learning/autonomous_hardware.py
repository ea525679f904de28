"""Autonomous mode on the real arms (``bilateral-run --backend dynamixel --camera FILE``).

The one loop (:func:`bilateral.drive.drive_follower`) with the arms behind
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

from bilateral.drive import drive_follower, hold_then_release
from bilateral.recorder import TICKS_PER_FRAME
from controllers.params import ControllerParams
from learning.follower_rig import GuardedLeaderHold, follower_rig
from learning.policy_source import PolicyCommand
from learning.runner import PolicyRunner
from robot_model.timing import CONTROL_PERIOD_S


def run_policy_on_arms(policy, state: dict, arms, camera, stop=None, params=None) -> dict:
    """One rollout of ``policy`` on ``arms`` (opened and shut down here) with frames from
    ``camera`` (:class:`bilateral.frames.SharedFrameCamera`); the report."""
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
        source = PolicyCommand(runner, rig, camera.read, act_when_tripped=False)
        run = drive_follower(
            arms,
            follower,
            source,
            runner.steps * TICKS_PER_FRAME,
            leader,
            stop=stop,
            first_measured=start,
        )
        k, step, camera_error = run.last_tick, source.steps, source.camera_error
        hold_then_release(arms, follower, source.cmd[0], k, leader)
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
