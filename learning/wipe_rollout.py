"""A policy performing the force task: the pad at a height it is not told, 50 Hz policy steps
on the follower's filtered (theta, omega, tau^res) and the 64 x 64 frame, the one loop of
:func:`bilateral.drive.drive_follower`.

The follower's controller follows from the policy's ``signals`` (learning.chunked.SIGNALS):
a policy that commands force (``bilateral``) drives the follower through the hybrid law with
the leader's predicted (theta, omega, tau^res), as in teleoperation; one that does not
(``position``, ``force-input``) drives it under position control (the ``position`` preset:
no force term), the controller such a policy's demonstrations would be replayed with. The
figures are those of the operator's wipes (sim.wipe.stroke_metrics) at the nominal F* = 3 N.
"""

from __future__ import annotations

import math

import numpy as np

from bilateral.arms import SimArms
from bilateral.drive import drive_follower
from bilateral.recorder import TICKS_PER_FRAME
from bilateral.tasks.wipe.operator import PARKED_OBJECT_XY, TARGET_FORCE_N
from controllers.params import ControllerParams
from learning.follower_rig import follower_rig, perturbed_start
from learning.policy_source import PolicyCommand
from learning.runner import PolicyRunner
from robot_model import spec


def policy_signals(state: dict) -> str:
    """The checkpoint's ``signals`` (``bilateral`` for every family or checkpoint without)."""
    model = (state.get("config") or {}).get("model") or {}
    return str(model.get("signals", "bilateral"))


def pad_stiffness(scene) -> float | None:
    """The stiffness of the scene's spring pad as MuJoCo has it [N/m] (None: a contact pad)."""
    import mujoco

    joint = mujoco.mj_name2id(scene.model, mujoco.mjtObj.mjOBJ_JOINT, "wipe_pad_slide")
    return float(scene.model.jnt_stiffness[joint]) if joint >= 0 else None


def rollout_steps(runner_steps: int, horizon_scale: float) -> int:
    """50 Hz steps of a rollout: ``horizon_scale`` times the checkpoint's padded demonstration
    length (``runner_steps``), rounded up."""
    if not (math.isfinite(horizon_scale) and 0.1 <= horizon_scale <= 10.0):
        raise ValueError(f"horizon scale {horizon_scale}: expected 0.1..10")
    return math.ceil(runner_steps * horizon_scale - 1e-9)


def run_wipe_policy(
    policy, state: dict, height: float, seed: int, pad=None, horizon_scale: float = 1.0
) -> dict:
    """One rollout at pad ``height`` [m]; ``seed`` perturbs the pad's place and the start
    pose; it lasts ``horizon_scale`` times the demonstrations' padded length (1: as Table I's
    evaluation). The report: success, the stroke figures, the normal force per tick."""
    import mujoco

    from bilateral.task import START_POSE
    from sim.render import Camera
    from sim.scene import Scene, SceneConfig
    from sim.wipe import (
        InkTracker,
        WipePad,
        pad_offset,
        set_pad_height,
        stroke_metrics,
        wipe_success,
    )

    pad = pad or WipePad()
    signals = policy_signals(state)
    commands_force = signals == "bilateral"
    params = ControllerParams.preset("simulation" if commands_force else "position")
    scene = Scene(SceneConfig(wipe_pad=pad))
    offset = pad_offset(pad, seed)
    set_pad_height(scene, pad, height, offset)
    start = START_POSE.copy()
    start[spec.GRIPPER] = spec.LOWER_LIMIT[spec.GRIPPER]
    q0 = perturbed_start(start, seed)
    q0[spec.GRIPPER] = start[spec.GRIPPER]
    scene.reset(2.0, start, q0)
    scene.object_qpos[:3] = (*PARKED_OBJECT_XY, scene.config.object_half_size[2])
    mujoco.mj_forward(scene.model, scene.data)
    arms = SimArms(scene)
    rig = follower_rig(arms.read(), start, params)
    camera = Camera(scene.model, "policy", 64)
    runner = PolicyRunner(policy, state)
    steps = rollout_steps(runner.steps, horizon_scale)
    runner.reset()
    ink = InkTracker(scene, pad, 0.5 * TARGET_FORCE_N, offset)
    source = PolicyCommand(
        runner, rig, lambda out: camera.render(scene.data, out=out), commands_force=commands_force
    )
    tool = []

    def figures(_k):
        ink.update()
        tcp = scene.tcp_position(1)
        tool.append((tcp[0], tcp[2]))

    drive_follower(
        arms, rig.follower, source, steps * TICKS_PER_FRAME, rig.leader, after_write=figures
    )
    follower, guard = rig.follower, rig.guard
    camera.close()
    forces = np.array(ink.forces)
    metrics = stroke_metrics(
        forces, np.array(tool), pad, height, offset, TARGET_FORCE_N, ink.erased_fraction()
    )
    trips = len(follower.safety.events)
    return {
        "height_m": float(height),
        "seed": int(seed),
        "pad_stiffness_n_per_m": pad_stiffness(scene),
        "signals": signals,
        "controller": "hybrid (4-channel command)" if commands_force else "position preset",
        "horizon_scale": float(horizon_scale),
        "policy_steps": steps,
        "success": wipe_success(metrics, TARGET_FORCE_N, trips),
        **metrics,
        "trips": trips,
        "guard_events": dict(guard.counts),
        "force_n_every_10_ticks": np.round(forces[::10], 3).tolist(),
    }
