"""The force task: wipe a pad of unknown height with a target force F* (docs/wipe.md).

Its operator and wipe measurement are in :mod:`bilateral.tasks.wipe.operator`, its collection
in :mod:`bilateral.tasks.wipe.collect`, the pad in :mod:`sim.wipe`, the policy's rollout in
:mod:`learning.wipe_rollout` and its evaluation in :mod:`learning.wipe_eval`. The grid is the
pad's height in cm: demonstrations by default at 0, 1, 2, 3, 4; the evaluation at the 11
heights -0.5, 0, ..., 4.5.
"""

from __future__ import annotations

from bilateral.tasks import Task, TaskError, register_task
from robot_model import seeds
from sim.wipe import DEMO_HEIGHTS, EVAL_HEIGHTS, WipeError, check_height, height_index


def _check_height_cm(point: float) -> None:
    try:
        check_height(point / 100.0)
    except WipeError as exc:
        raise TaskError(str(exc)) from None


def check_wipe_options(parser, stiffness: float | None, horizon_scale: float) -> None:
    """Exit 2 through ``parser`` on a ``--stiffness`` outside 100..10000 N/m or a
    ``--horizon-scale`` outside 0.1..10 (the flags every ``--task wipe`` command shares)."""
    import math

    if stiffness is not None and not (math.isfinite(stiffness) and 100 <= stiffness <= 10_000):
        parser.error(f"--stiffness {stiffness}: expected 100..10000 N/m")
    if not (math.isfinite(horizon_scale) and 0.1 <= horizon_scale <= 10.0):
        parser.error(f"--horizon-scale {horizon_scale}: expected 0.1..10")


WIPE = register_task(
    Task(
        name="wipe",
        summary="wipe a pad of unknown height with the target force (docs/wipe.md)",
        grid_flag="--heights",
        grid_unit="cm",
        collect_grid=tuple(round(h * 100, 4) for h in DEMO_HEIGHTS),
        eval_grid=tuple(round(h * 100, 4) for h in EVAL_HEIGHTS),
        check_point=_check_height_cm,
        rollout_seed=lambda seed, cm, trial: seeds.wipe_trial_seed(
            seed, height_index(cm / 100.0), trial
        ),
        collect="bilateral.tasks.wipe.collect:collect_heights_cm",
        evaluate="learning.wipe_eval:evaluate_heights_cm",
        collect_options=("rest_s", "park_rise_cm"),
        eval_options=("stiffness", "horizon_scale"),
        replay="bilateral.tasks.wipe.replay:replay_world",
        check_options=lambda parser, args: check_wipe_options(
            parser, getattr(args, "stiffness", None), getattr(args, "horizon_scale", 1.0)
        ),
    )
)
