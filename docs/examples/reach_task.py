"""A third task as a user would add one (docs/tasks.md): ``reach`` turns the arm's base.

The operator's hand turns the leader's base joint by 0.1 rad per grid point from the start
pose (a minimum-jerk move over 1 s, then held), the follower follows under the 4-channel law,
and the logger records both arms and the camera: a demonstration in the format of every
other collection. A policy succeeds when the follower's base joint stays within 0.05 rad of
the target over the last 0.5 s of its rollout.

Nothing outside this file changes. Register it for the command lines with::

    PYTHONPATH=docs/examples BILATERAL_TASKS=reach_task \\
        bilateral-collect --task reach --out DATA --points -2 2 --per-position 2
    PYTHONPATH=docs/examples BILATERAL_TASKS=reach_task \\
        bilateral-eval --task reach --policy RUN/best.pt --points -2 0 2 --trials 2 --out EVAL

The rollout is the product's one loop (bilateral.drive.drive_follower) with the policy as its
command source (learning.policy_source.PolicyCommand); this file only says where the arm
starts, what the operator does, and what counts as success.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from bilateral.tasks import Task, TaskError, register_task
from robot_model import seeds

RAD_PER_POINT = 0.1
DURATION_S = 2.5
MOVE_S = 1.0
TOLERANCE_RAD = 0.05
SETTLED_S = 0.5
GRID = (-3.0, -2.0, -1.0, 0.0, 1.0, 2.0, 3.0)


def check_point(point: float) -> None:
    if not -3.0 <= point <= 3.0:
        raise TaskError(f"point {point}: expected -3..3 (0.1 rad of the base joint each)")


def target_pose(point: float) -> np.ndarray:
    from bilateral.task import START_POSE

    pose = START_POSE.copy()
    pose[0] += RAD_PER_POINT * point
    return pose


def _reference(start: np.ndarray, goal: np.ndarray):
    def reference(t: float) -> tuple[np.ndarray, np.ndarray]:
        s = min(max(t / MOVE_S, 0.0), 1.0)
        shape = 10 * s**3 - 15 * s**4 + 6 * s**5  # minimum jerk
        rate = (30 * s**2 - 60 * s**3 + 30 * s**4) / MOVE_S if t < MOVE_S else 0.0
        return start + (goal - start) * shape, (goal - start) * rate

    return reference


def collect(out, points, per_point, val_per_point, seed=0, progress=True, stop=None) -> dict:
    """``per_point`` demonstrations at each grid point (the last ``val_per_point`` of each for
    validation), appended to ``out``; summary.json lists them."""
    from bilateral.collection_dir import collector_lock, episode_metrics
    from bilateral.operator import JointImpedanceOperator
    from bilateral.recorder import EpisodeRecorder
    from bilateral.session import BilateralSession
    from bilateral.storage import next_index, write_episode, write_json_atomic
    from bilateral.task import START_POSE
    from robot_model.timing import ticks
    from sim.render import AsyncCamera

    out = Path(out)
    with collector_lock(out):
        episode_dir = out / "episodes"
        session = BilateralSession()
        camera = AsyncCamera(session.scene.model, "policy", 64)
        recorder = EpisodeRecorder(ticks(DURATION_S))
        first = next_index(episode_dir) if episode_dir.is_dir() else 0
        jobs = [(p, "val" if k >= per_point - val_per_point else "train")
                for p in points for k in range(per_point)]  # fmt: skip
        rows = []
        for i, (point, split) in enumerate(jobs):
            if stop is not None and stop():
                break
            episode_seed = seeds.episode_seed(seed, first + i)
            session.reset(2.0, START_POSE, START_POSE)
            operator = JointImpedanceOperator(_reference(START_POSE, target_pose(point)))
            recorder.reset()
            for _ in range(ticks(DURATION_S)):
                if recorder.frame_due():
                    camera.request(session.scene.data, recorder.frame_slot())
                    recorder.frame_taken(session.scene.time)
                session.tick(operator, recorder=recorder)
            camera.wait()
            error = abs(float(recorder.theta[recorder.n - 1, 1, 0]) - target_pose(point)[0])
            attrs = {
                "task": "reach",
                "target_point": float(point),
                "object_position": 2.0,
                "split": split,
                "seed": int(episode_seed),
                "controller_params": session.params.to_toml(),
                **episode_metrics(recorder, False, False),
            }
            path = write_episode(episode_dir, recorder.episode(attrs))
            rows.append({"file": f"episodes/{path.name}", "point": point, "split": split,
                         "final_error_rad": round(error, 4),
                         "success": bool(error < TOLERANCE_RAD)})  # fmt: skip
        camera.close()
        summary = {"task": "reach", "episodes": rows}
        write_json_atomic(out / "summary.json", summary)
    return summary


def rollout(policy, state, point: float, seed: int) -> dict:
    """One rollout of a loaded policy toward grid ``point``; the row of success.json."""
    from bilateral.arms import SimArms
    from bilateral.drive import drive_follower
    from bilateral.recorder import TICKS_PER_FRAME
    from bilateral.task import START_POSE
    from controllers.params import ControllerParams
    from learning.follower_rig import follower_rig, perturbed_start
    from learning.policy_source import PolicyCommand
    from learning.runner import PolicyRunner
    from robot_model.timing import ticks
    from sim.render import Camera
    from sim.scene import Scene

    scene = Scene()
    scene.reset(2.0, START_POSE, perturbed_start(START_POSE, seed), perturbation_seed=seed)
    arms = SimArms(scene)
    rig = follower_rig(arms.read(), START_POSE, ControllerParams.preset("simulation"))
    camera = Camera(scene.model, "policy", 64)
    runner = PolicyRunner(policy, state)
    runner.reset()
    source = PolicyCommand(runner, rig, lambda frame: camera.render(scene.data, out=frame))
    n_ticks = ticks(DURATION_S) // TICKS_PER_FRAME * TICKS_PER_FRAME
    goal = target_pose(point)[0]
    errors = np.zeros(n_ticks)

    def after_write(k: int) -> None:
        errors[k] = abs(scene.true_angles()[1][0] - goal)

    drive_follower(arms, rig.follower, source, n_ticks, rig.leader, after_write=after_write)
    camera.close()
    settled = errors[-ticks(SETTLED_S) :]
    return {
        "point": float(point),
        "seed": int(seed),
        "policy_steps": source.steps,
        "max_settled_error_rad": round(float(settled.max()), 4),
        "success": bool(settled.max() < TOLERANCE_RAD),
    }


def evaluate(policy, points, trials, out, workers=1, seed=0, progress=True, resume=False,
             stop=None) -> dict:  # fmt: skip
    """``policy`` at each point x ``trials``, one after another (``workers`` and ``resume``
    are accepted and not used by this example); out/success.json and out/success.md."""
    from bilateral.storage import write_json_atomic
    from learning.runner import load_policy

    policy_module, state = load_policy(policy)
    rows = []
    for point in points:
        for trial in range(trials):
            if stop is not None and stop():
                break
            trial_seed = REACH.rollout_seed(seed, point, trial)
            rows.append(rollout(policy_module, state, point, trial_seed))
    rate = sum(r["success"] for r in rows) / max(len(rows), 1)
    report = {"task": "reach", "policy": str(policy), "success_rate": rate, "rollouts": rows}
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    write_json_atomic(out / "success.json", report)
    lines = ["| point | seed | success | settled error [rad] |", "|---|---|---|---|"]
    lines += [f"| {r['point']:+.1f} | {r['seed']} | {'yes' if r['success'] else 'no'} | "
              f"{r['max_settled_error_rad']:.3f} |" for r in rows]  # fmt: skip
    (out / "success.md").write_text("\n".join(lines) + "\n")
    return report


REACH = register_task(
    Task(
        name="reach",
        summary="turn the base joint 0.1 rad per point (docs/examples/reach_task.py)",
        grid_flag="--points",
        grid_unit="0.1 rad of the base joint",
        collect_grid=(-2.0, 0.0, 2.0),
        eval_grid=GRID,
        check_point=check_point,
        rollout_seed=lambda seed, point, trial: seeds.rollout_seed(seed, trial, point + 2.0),
        collect="reach_task:collect",
        evaluate="reach_task:evaluate",
    )
)
