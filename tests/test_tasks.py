"""The task registry (bilateral.tasks): the two built-in tasks, their grids and seeds, and the
errors a bad lookup or a bad definition gives."""

from dataclasses import replace

import pytest

from bilateral.tasks import TaskError, get_task, register_task, task_names
from robot_model import seeds


def test_the_built_in_tasks_and_their_grids():
    assert task_names() == ("pick-place", "wipe")
    pick, wipe = get_task("pick-place"), get_task("wipe")
    assert pick.eval_grid == (-0.5, 0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0, 4.5)
    assert wipe.eval_grid == pick.eval_grid and wipe.collect_grid == (0.0, 1.0, 2.0, 3.0, 4.0)
    assert (pick.grid_flag, wipe.grid_flag) == ("--positions", "--heights")
    # the seeds every record was evaluated with
    assert pick.rollout_seed(0, 2.0, 3) == seeds.rollout_seed(0, 3, 2.0) == 3097
    assert [wipe.rollout_seed(s, -0.5, 0) for s in (0, 1)] == [50_000, 70_000]
    assert wipe.rollout_seed(0, 4.5, 4) == 51_004 and wipe.rollout_seed(0, -1.0, 0) == 49_900
    from learning.evaluate import evaluate
    from learning.wipe_eval import evaluate_heights_cm

    assert pick.resolve("evaluate") is evaluate and wipe.resolve("evaluate") is evaluate_heights_cm
    with pytest.raises(TaskError, match="pad height 0.06 m: expected -0.01..0.05 m"):
        wipe.check_point(6.0)
    with pytest.raises(TaskError, match="position"):
        pick.check_point(9.0)


def test_bad_lookups_and_definitions_are_clear_errors():
    with pytest.raises(TaskError, match="unknown task 'pour': expected one of pick-place, wipe"):
        get_task("pour")
    wipe = get_task("wipe")
    with pytest.raises(TaskError, match="'wipe' is already registered"):
        register_task(replace(wipe, summary="another"))
    assert register_task(wipe) is wipe  # the same definition again is harmless
    with pytest.raises(TaskError, match="expected a lower-case word"):
        register_task(replace(wipe, name="Wipe "))
    with pytest.raises(TaskError, match="expected 'module:function'"):
        register_task(replace(wipe, name="wipe2", evaluate="learning.wipe_eval"))
    broken = replace(wipe, name="wipe3", collect="bilateral.tasks.wipe.collect:nothing")
    with pytest.raises(TaskError, match="task 'wipe3': collect = .*nothing"):
        broken.resolve("collect")
