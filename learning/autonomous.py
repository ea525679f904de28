"""Autonomous follower mode (``bilateral-run``): the trained policy drives the follower.

The follower keeps its 500 Hz hybrid controller. The follower's (theta, omega, tau^res) pass
every tick through the causal low-pass filter of the training-set builder
(:class:`controllers.filters.SignalLowPass`). Every 20 ms (10 ticks) the policy takes the
filtered features and the current 64x64 camera frame and predicts the leader's next
(theta, omega, tau^res); after :class:`controllers.safety.CommandGuard` (NaN held, joint limits,
jump bound, saturation) it is the follower's command for the next 10 ticks, held constant (as
the lab's code does; ``interpolate=True`` ramps theta linearly instead). The leader is gone: it
is held still at its start pose. The run lasts the padded episode length of the training data.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from bilateral.drive import drive_follower
from bilateral.link import FOLLOWER
from bilateral.recorder import TICKS_PER_FRAME
from bilateral.session import Watchdog, WatchedReceiver
from bilateral.storage import write_json_atomic
from bilateral.task import START_POSE
from controllers.hybrid import pack_response
from controllers.params import ControllerParams
from learning.dataset import joint_features
from learning.follower_rig import follower_rig, perturbed_start
from learning.policy_source import LinkedCommand, PolicyCommand, link_allows_policy
from learning.runner import PolicyRunner


@dataclass
class RunResult:
    lifted: bool
    placed: bool
    report: dict
    features: np.ndarray  # (T, 24) filtered follower features at the policy steps
    raw_features: np.ndarray  # (N, 24) unfiltered follower features at every 500 Hz tick
    frames: np.ndarray  # (T, 64, 64, 3)
    predictions: np.ndarray  # (T, 24) raw policy outputs


def run_policy(
    policy,
    state: dict,
    position: float,
    seed: int = 0,
    video=None,
    prediction_hook=None,
    interpolate: bool = False,
    link=None,
    params: ControllerParams | None = None,
    stop=None,
    watchdog: tuple[int, int | None, int] | None = None,
    image_lowpass_hz: float = 0.0,
) -> RunResult:
    """One autonomous rollout of ``policy`` (see module docstring).

    ``prediction_hook(step, prediction) -> prediction`` can alter the policy's output (tests
    inject NaN with it); ``link`` (a :mod:`bilateral.link` link) carries the command from the
    policy to the follower, with the watchdog ``(timeout_ticks, rearm_after, max_age_ticks)``;
    ``image_lowpass_hz`` > 0 low-passes the image features (:class:`PolicyRunner`).
    """
    from bilateral.arms import SimArms
    from sim.render import Camera
    from sim.scene import Scene

    if interpolate and link is not None:
        raise ValueError("interpolate ramps the command in process; it cannot be used over a link")
    if link is not None and not link_allows_policy(link):
        raise ValueError(
            "the link does not let the policy command the follower: build it for autonomous "
            "mode (bilateral.link_cli.make_link(..., mode='autonomous'))"
        )
    params = params or ControllerParams.preset("simulation")
    scene = Scene()
    scene.reset(position, START_POSE, perturbed_start(START_POSE, seed), perturbation_seed=seed)
    arms = SimArms(scene)
    rig = follower_rig(arms.read(), START_POSE, params)
    follower, guard = rig.follower, rig.guard
    camera = Camera(scene.model, "policy", 64)
    runner = PolicyRunner(policy, state, image_lowpass_hz=image_lowpass_hz)
    runner.reset()
    steps = runner.steps
    n_ticks = steps * TICKS_PER_FRAME
    features = np.zeros((steps, 24), np.float32)
    raw_features = np.zeros((n_ticks, 24), np.float32)
    frames = np.zeros((steps, 64, 64, 3), np.uint8)
    predictions = np.zeros((steps, 24), np.float32)

    def observed(k, r, _filtered):
        raw_features[k] = joint_features(r.theta[0], r.omega[0], r.tau_res[0])

    def acted(step, frame, filtered, prediction):
        frames[step], features[step], predictions[step] = frame, filtered, prediction

    policy_command = PolicyCommand(
        runner,
        rig,
        lambda out: camera.render(scene.data, out=out),
        interpolate=interpolate,
        prediction_hook=prediction_hook,
        on_observe=observed,
        on_act=acted,
    )
    source = policy_command
    if link is not None:
        receiver = WatchedReceiver(
            link,
            FOLLOWER,
            Watchdog(*(watchdog or (10, None, 25))),
            pack_response(*policy_command.cmd),
        )
        source = LinkedCommand(policy_command, link, receiver, follower)
    max_tau, lifted = 0.0, False

    def tick_figures(k, _measured, torque):
        nonlocal max_tau, lifted
        if k % TICKS_PER_FRAME == 0:
            lifted = lifted or scene.lifted()
        max_tau = max(max_tau, float(np.max(np.abs(torque[1]) / params.torque_clip)))
        if video is not None and k % 20 == 0:
            video.add(scene.data)

    run = drive_follower(
        arms, follower, source, n_ticks, rig.leader, stop=stop, on_tick=tick_figures
    )
    if run.stopped:
        follower.safety.emergency_stop(run.last_tick)  # the follower holds; the run ends here
    k, step = run.last_tick, policy_command.steps
    camera.close()
    lifted = lifted or scene.lifted()
    placed = scene.placed()
    report = {
        "position": float(position),
        "seed": int(seed),
        "lifted": bool(lifted),
        "placed": bool(placed),
        "policy_steps": step,
        "duration_s": k * 0.002 + 0.002,
        "command": "interpolated" if interpolate else "held",
        "guard_events": dict(guard.counts),
        "controller_events": {
            "counts": dict(follower.safety.counts),
            "events": [e.as_dict() for e in follower.safety.events],
        },
        "max_torque_over_clip": max_tau,
        "link": (
            {"stats": link.report(), "events": source.events}
            if link is not None
            else {"kind": "in-process"}
        ),
    }
    return RunResult(
        lifted,
        placed,
        report,
        features[:step],
        raw_features[: k + 1],
        frames[:step],
        predictions[:step],
    )


def main(argv: list[str] | None = None) -> int:
    from learning.checkpoint import CheckpointError
    from learning.runner import load_policy
    from sim.scene import PositionError, grid_to_xy

    parser = argparse.ArgumentParser(
        prog="bilateral-run",
        description="Autonomous follower mode: a trained policy commands the follower.",
    )
    parser.add_argument(
        "--policy",
        type=Path,
        required=True,
        help="checkpoint (RUN/best.pt) or ensemble file (*.toml, learning/ensemble.py)",
    )
    from bilateral.tasks import task_names

    parser.add_argument(
        "--task",
        choices=task_names(),
        default="pick-place",
        help="what the policy does (bilateral.tasks; default pick-place)",
    )
    parser.add_argument(
        "--position", type=float, help="object grid position (--task pick-place; required)"
    )
    parser.add_argument("--height", type=float, help="--task wipe: the pad's height [cm], -1..5")
    parser.add_argument(
        "--stiffness", type=float, help="--task wipe: the pad's stiffness [N/m] (default 1000)"
    )
    parser.add_argument(
        "--horizon-scale",
        type=float,
        default=1.0,
        help="--task wipe: the rollout's length as a multiple of the demonstrations' padded "
        "length (default 1)",
    )
    parser.add_argument(
        "--seed", type=int, default=0, help="seed of the object and initial-pose perturbation"
    )
    parser.add_argument(
        "--interpolate",
        action="store_true",
        help="ramp theta between policy steps instead of holding it",
    )
    parser.add_argument("--video", type=Path, help="MP4 of the run")
    parser.add_argument("--json", type=Path, help="JSON report (outcome, guard events)")
    parser.add_argument("--force", action="store_true", help="overwrite existing outputs")
    parser.add_argument(
        "--camera",
        type=Path,
        help="--backend dynamixel: the frame file a camera process publishes the 64x64 policy "
        "view into (bilateral.frames; bilateral-dynamixel serve --camera for the emulator)",
    )
    from bilateral.link_cli import add_link_arguments, check_link_arguments, link_from_args

    add_link_arguments(parser)
    from bilateral.dynamixel.options import add_backend_arguments

    add_backend_arguments(parser)
    args = parser.parse_args(argv)
    check_link_arguments(args, parser)
    if args.task == "wipe":
        return _main_wipe(args, parser)
    if args.height is not None or args.stiffness is not None or args.horizon_scale != 1.0:
        parser.error("--height, --stiffness and --horizon-scale are for --task wipe")
    if args.position is None:
        parser.error("--position is required (the object's grid position)")
    if args.backend == "dynamixel":
        return _main_hardware(args, parser)
    try:
        grid_to_xy(args.position)
    except PositionError as exc:
        parser.error(f"--position: {exc}")
    if args.seed < 0:
        parser.error(f"--seed {args.seed}: expected >= 0")
    for out in (args.video, args.json):
        if out is not None and out.exists() and not args.force:
            parser.exit(2, f"bilateral-run: error: {out} exists; pass --force to overwrite\n")
    try:
        policy, state = load_policy(args.policy)
    except CheckpointError as exc:
        print(f"bilateral-run: error: {exc}", file=sys.stderr)
        return 2
    torch.set_num_threads(1)
    video = None
    if args.video is not None:
        from bilateral.video import EpisodeVideo

        video = EpisodeVideo(args.video, overwrite=args.force)
    from bilateral.signals import graceful_stop

    link, _, watchdog = link_from_args(args, parser, mode="autonomous")
    try:
        with graceful_stop() as stop:
            result = run_policy(
                policy,
                state,
                args.position,
                args.seed,
                video,
                interpolate=args.interpolate,
                stop=stop,
                link=link,
                watchdog=(watchdog.timeout_ticks, watchdog.rearm_after, watchdog.max_age_ticks),
            )
    finally:
        if link is not None:
            link.close()
    if video is not None:
        video.finish()
    if args.json is not None:
        write_json_atomic(args.json, result.report)
    rep = result.report
    print(
        f"position {args.position}: lifted {rep['lifted']}, placed {rep['placed']} "
        f"({rep['policy_steps']} policy steps, {rep['duration_s']:.2f} s)"
    )
    print(f"guard events: {rep['guard_events'] or 'none'}")
    return 130 if stop() else 0


def _main_wipe(args, parser) -> int:
    """``--task wipe``: one rollout of the force task at ``--height`` in simulation."""

    from bilateral.tasks import TaskError, get_task
    from learning.checkpoint import CheckpointError
    from learning.runner import load_policy
    from learning.wipe_rollout import run_wipe_policy
    from sim.wipe import WipePad

    given = [flag for flag, on in (("--position", args.position is not None),
                                   ("--video", args.video is not None),
                                   ("--interpolate", args.interpolate),
                                   ("--link", args.link != "local"),
                                   ("--backend", args.backend != "sim")) if on]  # fmt: skip
    if given:
        parser.error(f"{', '.join(given)}: not for --task wipe (simulated, at --height)")
    if args.height is None:
        parser.error("--task wipe needs --height CM (the pad's height)")
    try:
        get_task("wipe").check_point(args.height)
    except TaskError as exc:
        parser.error(f"--height: {exc}")
    from bilateral.tasks.wipe import check_wipe_options

    check_wipe_options(parser, args.stiffness, args.horizon_scale)
    if args.seed < 0:
        parser.error(f"--seed {args.seed}: expected >= 0")
    if args.json is not None and args.json.exists() and not args.force:
        parser.exit(2, f"bilateral-run: error: {args.json} exists; pass --force to overwrite\n")
    torch.set_num_threads(1)  # as each evaluation worker: the same rollout, bit for bit
    try:
        policy, state = load_policy(args.policy)
    except CheckpointError as exc:
        print(f"bilateral-run: error: {exc}", file=sys.stderr)
        return 2
    pad = WipePad() if args.stiffness is None else WipePad(stiffness_n_per_m=args.stiffness)
    row = run_wipe_policy(policy, state, args.height / 100.0, args.seed, pad=pad,
                          horizon_scale=args.horizon_scale)  # fmt: skip
    if args.json is not None:
        write_json_atomic(args.json, row)
    print(
        f"height {args.height:+.1f} cm: {'success' if row['success'] else 'failure'} (ink "
        f"erased {row['erased_fraction']:.2f}, peak {row['peak_force_n']:.1f} N, stroke "
        f"without contact {row['no_contact_fraction']:.2f}, {row['policy_steps']} policy steps)"
    )
    return 0


def _main_hardware(args, parser) -> int:
    """``--backend dynamixel``: the policy on the real follower, frames from ``--camera``."""
    from bilateral.dynamixel.backend import DynamixelArms, DynamixelError
    from bilateral.dynamixel.options import config_from_args
    from bilateral.frames import FrameError, SharedFrameCamera
    from bilateral.signals import graceful_stop
    from learning.autonomous_hardware import run_policy_on_arms
    from learning.checkpoint import CheckpointError
    from learning.runner import load_policy

    if args.camera is None:
        parser.error("--backend dynamixel needs --camera FILE: the policy reads the camera")
    if args.video is not None or args.interpolate or args.link != "local":
        parser.error("--backend dynamixel: --video, --interpolate and --link are simulation-only")
    if args.json is not None and args.json.exists() and not args.force:
        parser.exit(2, f"bilateral-run: error: {args.json} exists; pass --force to overwrite\n")
    config = config_from_args(args, parser)
    try:
        policy, state = load_policy(args.policy)
        camera = SharedFrameCamera(args.camera)
    except (CheckpointError, FrameError) as exc:
        print(f"bilateral-run: error: {exc}", file=sys.stderr)
        return 2
    torch.set_num_threads(1)
    try:
        with graceful_stop() as stop:
            report = run_policy_on_arms(policy, state, DynamixelArms(config), camera, stop)
    except DynamixelError as exc:
        print(f"bilateral-run: error: {exc}", file=sys.stderr)
        return 2
    finally:
        camera.close()
    report["position"] = float(args.position)
    if args.json is not None:
        write_json_atomic(args.json, report)
    trips = report["controller_events"]["events"]
    print(f"{report['policy_steps']} policy steps on the real follower; {len(trips)} trips")
    if stop():
        print(f"stopped by {stop.signal_name}: the arms were shut down", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
