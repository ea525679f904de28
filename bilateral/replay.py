"""``bilateral-replay``: replay a recorded run and say whether the replay matched it.

The episode's task (its ``task`` attribute; bilateral.tasks) sets the scene up as recorded:
pick-and-place places the object at its recorded pose, the wipe puts the pad at its recorded
height and place. The recorded leader response (theta, omega, tau^res) commands the
follower's controller tick by tick through the one follower loop (bilateral.drive), exactly as
the leader did during teleoperation; the leader itself is played back kinematically (it
touches nothing). The replay is then compared with the recording: RMS difference of the
follower's angles and of tau^res per joint, and whether the task's outcome (lifted and placed;
wiped) was reproduced. No peer's replay makes this check.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bilateral.arms import SimArms
from bilateral.drive import drive_follower, hold_then_release
from bilateral.storage import Episode, EpisodeError, read_episode, write_json_atomic
from controllers.hybrid import HybridController
from controllers.params import ControllerParams, ParameterError
from robot_model import spec
from robot_model.dynamics import ArmDynamics


@dataclass
class ReplayResult:
    theta: np.ndarray  # (N, 8) replayed follower angles
    tau_res: np.ndarray  # (N, 8)
    lifted: bool | None  # pick-and-place's outcome (None: not observed, or another task)
    placed: bool | None
    report: dict


class RecordedCommand:
    """The recorded leader response as the follower's command source: tick ``k`` gets the
    leader's (theta, omega, tau^res) of sample ``k``, as during teleoperation."""

    def __init__(self, ep: Episode) -> None:
        self.ep = ep

    def command(self, k: int, _response) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self.ep.theta[k, 0], self.ep.omega[k, 0], self.ep.tau_res[k, 0]


def _params(ep: Episode, path) -> ControllerParams:
    text = ep.attrs.get("controller_params")
    if not isinstance(text, str):
        raise EpisodeError(path, "controller_params", "missing attribute")
    import tomllib

    try:
        return ControllerParams.from_dict(tomllib.loads(text), source=f"{path}: controller_params")
    except (tomllib.TOMLDecodeError, ParameterError) as exc:
        raise EpisodeError(path, "controller_params", str(exc)) from None


def episode_task(ep: Episode, path="episode", expected: str | None = None):
    """The task an episode was recorded for (its ``task`` attribute; pick-and-place without
    one), as bilateral.tasks has it; EpisodeError if it is unknown, has no replay, or is not
    ``expected``."""
    from bilateral.tasks import TaskError, get_task

    name = str(ep.attrs.get("task", "pick-place"))
    if expected is not None and name != expected:
        raise EpisodeError(path, "task", f"recorded for --task {name}, not {expected}")
    try:
        task = get_task(name)
    except TaskError as exc:
        raise EpisodeError(path, "task", str(exc)) from None
    if task.replay is None:
        raise EpisodeError(path, "task", f"task {name!r} has no replay (bilateral.tasks.Task)")
    return task


def replay(
    ep: Episode, path="episode", video=None, stop=None, task: str | None = None
) -> ReplayResult | None:
    """Replay ``ep`` in a fresh scene of its task (see module docstring; ``task`` given: the
    episode must be of that task); None if ``stop()`` became true."""
    params = _params(ep, path)
    world = episode_task(ep, path, task).resolve("replay")(ep, path)
    scene = world.scene
    arms = SimArms(scene)
    follower = HybridController(params, n_arms=1, dynamics=[ArmDynamics()])
    follower.reset(arms.read()[1:])
    n = ep.n_samples
    theta = np.zeros((n, 8))
    tau_res = np.zeros((n, 8))
    leader_qpos = scene.arms[0].qpos
    leader_mimic = scene.arms[0].mimic_qpos

    def tick(k, _measured, _torque):
        if video is not None and k % 20 == 0:
            video.add(scene.data)
        theta[k], tau_res[k] = follower.theta[0], follower.tau_res[0]
        scene.data.qpos[leader_qpos] = ep.theta[k, 0]  # kinematic playback of the leader
        scene.data.qpos[leader_mimic] = ep.theta[k, 0, spec.GRIPPER]
        scene.data.qvel[scene.arms[0].dof] = 0.0

    run = drive_follower(arms, follower, RecordedCommand(ep), n, stop=stop, on_tick=tick,
                         after_write=world.after_write)  # fmt: skip
    if run.stopped:
        return None
    return compare(ep, path, theta, tau_res, world.outcome(), follower.safety, world.recorded)


def compare(ep: Episode, path, theta, tau_res, replayed, safety, recorded=None) -> ReplayResult:
    """The replay's figures against the recording. ``replayed``: the replay's outcome (a dict
    of its task's, e.g. lifted and placed), None when nothing observed it (the real arms);
    ``recorded``: the recording's (default: pick-and-place's lifted and placed)."""
    n = ep.n_samples
    d_theta = np.sqrt(np.mean((theta - ep.theta[:, 1]) ** 2, axis=0))
    d_tau = np.sqrt(np.mean((tau_res - ep.tau_res[:, 1]) ** 2, axis=0))
    # An episode of the real arms (bilateral.collect_hardware) records no outcome: the
    # comparison is then of the signals alone.
    known = bool(ep.attrs.get("outcome_known", True))
    if recorded is None:
        recorded = {
            "lifted": bool(ep.attrs.get("success_lifted")),
            "placed": bool(ep.attrs.get("success_placed")),
        }
    controlled = [j for j in range(8) if j != spec.LOCKED_JOINT]
    report = {
        "episode": str(path),
        "samples": n,
        "rms_theta_diff_rad": dict(zip(spec.JOINT_LABELS, d_theta.tolist(), strict=True)),
        "rms_tau_res_diff_Nm": dict(zip(spec.JOINT_LABELS, d_tau.tolist(), strict=True)),
        "max_rms_theta_diff_rad": float(d_theta[controlled].max()),
        "max_rms_tau_res_diff_Nm": float(d_tau[controlled].max()),
        "recorded": recorded if known else None,
        "replayed": replayed,
        "outcome_reproduced": recorded == replayed if known and replayed is not None else None,
        "safety": {
            "counts": dict(safety.counts),
            "events": [e.as_dict() for e in safety.events],
        },
    }
    replayed = replayed or {}
    return ReplayResult(theta, tau_res, replayed.get("lifted"), replayed.get("placed"), report)


# --- on the real arms (``--backend dynamixel``): the recorded leader response drives the real
# follower exactly as above; the real leader gets zero current (limp). Refused unless the
# follower starts within START_TOLERANCE_RAD of the recorded start on every joint: the
# replay's first command must not be a leap.
START_TOLERANCE_RAD = 0.1


def replay_on_arms(ep: Episode, arms, path="episode", stop=None) -> ReplayResult | None:
    """Replay ``ep`` on the follower of ``arms`` (opened and shut down here); None if
    ``stop()`` became true. The outcome is not observed (``lifted`` None)."""
    from bilateral.dynamixel.backend import DynamixelError

    params = _params(ep, path)
    arms.open()
    follower = HybridController(params, n_arms=1, dynamics=[ArmDynamics()])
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

        def tick(k, _measured, _torque):
            theta[k], tau_res[k] = follower.theta[0], follower.tau_res[0]

        run = drive_follower(
            arms,
            follower,
            RecordedCommand(ep),
            n,
            stop=stop,
            first_measured=start[None].repeat(2, 0),
            on_tick=tick,
        )
        stopped = run.stopped
        last = max(run.last_tick - 1, 0) if stopped else n - 1
        # The end, or a stop: hold the present pose for HOLD_S, then torque off.
        hold_then_release(arms, follower, ep.theta[last, 0], last + 1)
    finally:
        arms.close()
    if stopped:
        return None
    if not np.all(np.isfinite(theta)):
        raise EpisodeError(path, "theta", "the replay read non-finite angles")
    return compare(ep, path, theta, tau_res, None, follower.safety)


def plot_replay(ep: Episode, result: ReplayResult, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    joints = [j for j in range(8) if j != spec.LOCKED_JOINT]
    fig, axes = plt.subplots(len(joints), 2, figsize=(11, 2.0 * len(joints)), sharex=True)
    t = ep.time
    for row, j in enumerate(joints):
        ax = axes[row, 0]
        ax.plot(t, ep.theta[:, 1, j], label="recorded", lw=1.2)
        ax.plot(t, result.theta[:, j], "--", label="replayed", lw=1.0)
        ax.set_ylabel(f"{spec.JOINT_LABELS[j]}\ntheta [rad]", fontsize=8)
        ax = axes[row, 1]
        ax.plot(t, ep.tau_res[:, 1, j], lw=1.2)
        ax.plot(t, result.tau_res[:, j], "--", lw=1.0)
        ax.set_ylabel("tau_res [Nm]", fontsize=8)
    axes[0, 0].legend(fontsize=8)
    axes[-1, 0].set_xlabel("time [s]")
    axes[-1, 1].set_xlabel("time [s]")
    rep = result.report
    fig.suptitle(
        f"follower: recorded vs replayed; max RMS dtheta "
        f"{rep['max_rms_theta_diff_rad']:.4f} rad; outcome reproduced: "
        f"{rep['outcome_reproduced']}",
        fontsize=10,
    )
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _check_output(parser, path: Path | None, force: bool) -> None:
    if path is not None and path.exists() and not force:
        parser.exit(2, f"bilateral-replay: error: {path} exists; pass --force to overwrite\n")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="bilateral-replay",
        description="Replay a recorded episode: the recorded leader commands the follower, and "
        "the replay is compared with the recording.",
    )
    parser.add_argument("episode", type=Path, help="episode file (episode_NNNNN.h5)")
    parser.add_argument("--video", type=Path, help="MP4 of the replay (side view + camera)")
    parser.add_argument("--plot", type=Path, help="PNG overlaying recorded and replayed signals")
    parser.add_argument("--json", type=Path, help="JSON with the comparison figures")
    parser.add_argument("--force", action="store_true", help="overwrite existing outputs")
    from bilateral.tasks import task_names

    parser.add_argument(
        "--task",
        choices=task_names(),
        help="the task the episode must be of (default: the one it records; pick-and-place "
        "for an episode without one)",
    )
    from bilateral.dynamixel.options import add_backend_arguments

    add_backend_arguments(parser)
    args = parser.parse_args(argv)
    if args.backend == "dynamixel" and args.video is not None:
        parser.error("--video renders the simulation; not with --backend dynamixel")
    config = None
    if args.backend == "dynamixel":
        from bilateral.dynamixel.options import config_from_args

        config = config_from_args(args, parser)
    for out in (args.video, args.plot, args.json):
        _check_output(parser, out, args.force)
    try:
        ep = read_episode(args.episode)
        episode_task(ep, args.episode, args.task)
        video = None
        if args.video is not None:
            from bilateral.video import EpisodeVideo

            video = EpisodeVideo(args.video, overwrite=args.force)
        from bilateral.signals import graceful_stop

        with graceful_stop() as stop:
            if config is None:
                result = replay(ep, args.episode, video, stop, args.task)
            else:
                from bilateral.dynamixel.backend import DynamixelArms

                result = replay_on_arms(ep, DynamixelArms(config), args.episode, stop)
    except EpisodeError as exc:
        print(f"bilateral-replay: error: {exc}", file=sys.stderr)
        return 2
    except RuntimeError as exc:  # DynamixelError: the arms could not be opened or driven
        print(f"bilateral-replay: error: {exc}", file=sys.stderr)
        return 2
    if result is None:
        if video is not None:
            video.abort()
        print(f"bilateral-replay: stopped by {stop.signal_name}; nothing written", file=sys.stderr)
        return 130
    if video is not None:
        video.finish()
    rep = result.report
    if args.json is not None:
        write_json_atomic(args.json, rep)
    if args.plot is not None:
        plot_replay(ep, result, args.plot)
    print(f"replayed {args.episode} ({rep['samples']} samples at 500 Hz)")
    print(f"  max RMS follower angle difference  {rep['max_rms_theta_diff_rad']:.5f} rad")
    print(f"  max RMS follower tau_res difference {rep['max_rms_tau_res_diff_Nm']:.4f} Nm")
    if rep["outcome_reproduced"] is None:
        print(f"  outcome not compared (real arms); replayed {rep['replayed'] or 'unobserved'}")
    else:
        print(
            f"  recorded {rep['recorded']}, replayed {rep['replayed']}: "
            f"{'reproduced' if rep['outcome_reproduced'] else 'NOT reproduced'}"
        )
    for out in (args.video, args.plot, args.json):
        if out is not None:
            print(f"  wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
