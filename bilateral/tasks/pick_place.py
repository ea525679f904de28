"""The paper's task (Task design): pick the object at one of 11 grid positions -0.5..4.5, lift
it and place it at the centre. Its operator is bilateral.task, its collection bilateral.collect,
its evaluation learning.evaluate (Table I's layout)."""

from __future__ import annotations

from bilateral.tasks import ReplayWorld, Task, TaskError, register_task
from robot_model import seeds


def _check_position(point: float) -> None:
    from sim.scene import PositionError, grid_to_xy

    try:
        grid_to_xy(point)
    except PositionError as exc:
        raise TaskError(str(exc)) from None


def _grid() -> tuple[float, ...]:
    from sim.scene import GRID_POSITIONS

    return tuple(GRID_POSITIONS)


def replay_world(ep, path) -> ReplayWorld:
    """The object at its recorded grid position and pose (perturbation included); the outcome
    is whether it was lifted (checked every 10 ticks) and placed."""
    import mujoco

    from bilateral.storage import EpisodeError
    from sim.scene import PositionError, Scene

    scene = Scene()
    try:
        position = float(ep.attrs["object_position"])
        scene.reset(position, ep.theta[0, 0], ep.theta[0, 1])
    except PositionError as exc:
        raise EpisodeError(path, "object_position", str(exc)) from None
    scene.object_qpos[:] = ep.object_pose[0]
    mujoco.mj_forward(scene.model, scene.data)
    lifted = False

    def after_write(k: int) -> None:
        nonlocal lifted
        if k % 10 == 0:
            lifted = lifted or scene.lifted()

    def outcome() -> dict:
        return {"lifted": bool(lifted or scene.lifted()), "placed": bool(scene.placed())}

    recorded = {
        "lifted": bool(ep.attrs.get("success_lifted")),
        "placed": bool(ep.attrs.get("success_placed")),
    }
    return ReplayWorld(scene, recorded, outcome, after_write)


PICK_PLACE = register_task(
    Task(
        name="pick-place",
        summary="the paper's pick-and-place at the object's grid positions",
        grid_flag="--positions",
        grid_unit="grid position",
        collect_grid=(0.0, 1.0, 2.0, 3.0, 4.0),
        eval_grid=_grid(),
        check_point=_check_position,
        rollout_seed=lambda seed, point, trial: seeds.rollout_seed(seed, trial, point),
        collect="bilateral.collect:collect",
        evaluate="learning.evaluate:evaluate",
        replay="bilateral.tasks.pick_place:replay_world",
    )
)
