"""The paper's task (Task design): pick the object at one of 11 grid positions -0.5..4.5, lift
it and place it at the centre. Its operator is bilateral.task, its collection bilateral.collect,
its evaluation learning.evaluate (Table I's layout)."""

from __future__ import annotations

from bilateral.tasks import Task, TaskError, register_task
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
    )
)
