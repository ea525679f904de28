"""docs/examples/reach_task.py: a third task registered from outside the package, through
BILATERAL_TASKS, collected and evaluated by the product's command lines (docs/tasks.md)."""

import json
import subprocess
import sys

import numpy as np
import pytest

import bilateral.tasks as tasks
from bilateral.collect import main as collect_main
from bilateral.storage import read_episode
from learning.evaluate import main as eval_main
from tests.fixtures import CHUNKED_CHECKPOINT

ROOT = tasks.__file__.rsplit("/bilateral/", 1)[0]


@pytest.fixture
def reach(monkeypatch):
    monkeypatch.syspath_prepend(f"{ROOT}/docs/examples")
    monkeypatch.setenv(tasks.TASKS_ENV, "reach_task")
    yield tasks.get_task("reach")
    tasks._TASKS.pop("reach", None)  # the other tests see the two built-in tasks only
    sys.modules.pop("reach_task", None)


def test_a_third_task_collects_through_bilateral_collect(reach, tmp_path):
    out = tmp_path / "data"
    argv = ["--task", "reach", "--out", str(out), "--points", "-2", "2", "--per-position",
            "1", "--val-per-position", "0", "--no-progress"]  # fmt: skip
    assert collect_main(argv) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert [row["point"] for row in summary["episodes"]] == [-2.0, 2.0]
    for row, sign in zip(summary["episodes"], (-1, 1), strict=True):
        ep = read_episode(out / row["file"])
        start = ep.theta[0, 1, 0]
        # the follower turned with the leader by 0.2 rad toward the point, under the 4-ch law
        assert sign * (ep.theta[-1, 1, 0] - start) == pytest.approx(0.2, abs=0.03)
        assert np.abs(ep.theta[-1, 0, 0] - ep.theta[-1, 1, 0]) < 0.02
        assert ep.images.shape[0] == 125 and row["success"]


def test_a_third_task_evaluates_through_bilateral_eval_and_refuses_other_tasks_flags(
    reach, tmp_path, capsys
):
    out = tmp_path / "eval"
    argv = ["--task", "reach", "--policy", str(CHUNKED_CHECKPOINT), "--points", "1",
            "--trials", "1", "--out", str(out), "--no-progress"]  # fmt: skip
    assert eval_main(argv) == 0
    report = json.loads((out / "success.json").read_text())
    (row,) = report["rollouts"]
    assert row["policy_steps"] == 125 and row["seed"] == reach.rollout_seed(0, 1.0, 0)
    assert 0.0 <= row["max_settled_error_rad"] < 1.0
    for flags, message in ((["--heights", "1"], "--heights: not for --task reach"),
                           (["--stiffness", "500"], "--stiffness: not for --task reach"),
                           (["--points", "9"], "--points: point 9.0: expected -3..3")):  # fmt: skip
        with pytest.raises(SystemExit) as exit_:
            eval_main([*argv[:6], "--out", str(tmp_path / "x"), *flags])
        assert exit_.value.code == 2 and message in capsys.readouterr().err


def test_a_task_module_that_does_not_import_is_named(monkeypatch):
    monkeypatch.setenv(tasks.TASKS_ENV, "no_such_task_module")
    with pytest.raises(tasks.TaskError, match="BILATERAL_TASKS: cannot import task module"):
        tasks.task_names()


def test_the_environment_variable_reaches_the_installed_command_line(tmp_path):
    env = {"PYTHONPATH": f"{ROOT}/docs/examples:{ROOT}", "BILATERAL_TASKS": "reach_task",
           "PATH": "/usr/bin:/bin"}  # fmt: skip
    result = subprocess.run([sys.executable, "-m", "learning.evaluate", "--help"], env=env,
                            capture_output=True, text=True, cwd=tmp_path)  # fmt: skip
    assert result.returncode == 0 and "reach" in result.stdout.split("--task")[1][:80]
