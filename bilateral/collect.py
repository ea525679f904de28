"""Demonstration collection: the simulated operator performs the task through 4-channel
bilateral control while the logger records both arms at 500 Hz and the camera at 50 Hz.

``bilateral-collect --out DIR --positions 0 1 2 3 4 --per-position 5 --val-per-position 1``
is the paper's dataset (4 training + 1 validation demonstration at each of 5 positions).
"""

from __future__ import annotations

import argparse
import os
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bilateral.collection_dir import (  # noqa: F401  (re-exported: the collection's API)
    CONTROLLED,
    SUMMARY_FIELDS,
    CollectorBusy,
    collector_lock,
    episode_metrics,
    summarise,
)
from bilateral.operator import JointImpedanceOperator
from bilateral.recorder import EpisodeRecorder
from bilateral.session import BilateralSession
from bilateral.storage import (
    EpisodeError,
    list_episodes,
    next_index,
    read_episode_attrs,
    write_episode,
    write_json_atomic,
)
from bilateral.task import (
    DEMO_VARIATION,
    NO_DETOUR,
    SEGMENTS,
    START_POSE,
    Detour,
    Variation,
    plan_demonstration,
)
from robot_model import seeds
from robot_model.timing import CONTROL_RATE_HZ, ticks

#: Most demonstrations of one position in one collection (a bound, not a limit of the format).
MAX_PER_POSITION = 1000
TAIL_S = 0.4  # recorded after the plan ends, arms at rest


@dataclass
class DemoResult:
    episode: object
    metrics: dict


def run_demonstration(
    session: BilateralSession,
    camera,
    recorder: EpisodeRecorder,
    position: float,
    seed: int,
    variation: Variation = DEMO_VARIATION,
    video=None,
    stop=None,
    flow_through: tuple[str, ...] = (),
    detour: Detour = NO_DETOUR,
) -> DemoResult | None:
    """One teleoperated demonstration at grid ``position``; None if ``stop()`` became true.

    ``camera`` (:class:`sim.render.AsyncCamera`) renders the 50 Hz frames into the recorder;
    None records black frames (for operator-only measurements). ``flow_through``: segments whose
    end the operator's hand passes without stopping, ``detour``: corrective approaches
    (bilateral.task.plan_demonstration)."""
    scene = session.scene
    session.reset(position, START_POSE, START_POSE, perturbation_seed=seed)
    plan = plan_demonstration(
        session.dynamics[0],
        scene.object_pose()[:3],
        scene.config.object_half_size[2],
        np.random.default_rng(seed),
        variation,
        flow_through=flow_through,
        detour=detour,
    )
    operator = JointImpedanceOperator(plan)
    n = ticks(plan.duration + TAIL_S)
    recorder.reset()
    lifted = False
    for k in range(n):
        if stop is not None and stop():
            session.emergency_stop()  # both arms hold; the episode is discarded
            return None
        if recorder.frame_due():
            if camera is not None:
                camera.request(scene.data, recorder.frame_slot())
            recorder.frame_taken(scene.time)
            lifted = lifted or scene.lifted()
        if video is not None and k % (CONTROL_RATE_HZ // 25) == 0:
            video.add(scene.data)
        session.tick(operator, recorder=recorder)
    lifted = lifted or scene.lifted()
    placed = scene.placed()
    if camera is not None:
        camera.wait()
    metrics = episode_metrics(recorder, lifted, placed)
    attrs = {
        "object_position": float(position),
        "object_perturbation_m": scene.object_offset.tolist(),
        "seed": int(seed),
        "flow_through": " ".join(flow_through),
        "detour_probability": float(detour.probability),
        "detour_m": float(plan.detour_m),
        "detour_until_s": plan.detour_end_s,
        "controller_params": session.params.to_toml(),
        "safety": {
            "counts": dict(session.controller.safety.counts),
            "events": [e.as_dict() for e in session.controller.safety.events],
        },
        "link": session.link_report(),
        **metrics,
    }
    return DemoResult(recorder.episode(attrs), metrics)


def plan_collection(positions, per_position: int, val_per_position: int) -> list[tuple]:
    """(position, split) for every episode: the last ``val_per_position`` of each position
    are validation demonstrations."""
    jobs = []
    for p in positions:
        for k in range(per_position):
            jobs.append((float(p), "val" if k >= per_position - val_per_position else "train"))
    return jobs


def add_flow_through_argument(parser, help_text: str, default: tuple[str, ...] = ()) -> None:
    """The ``--flow-through SEGMENT...`` option of the commands that collect demonstrations
    (bilateral-collect, tools/research/reproduce_table1.py, tools/demo.py); ``help_text`` says
    what it does there. With a ``default``, a bare ``--flow-through`` (no segment) means none."""
    parser.add_argument(
        "--flow-through",
        nargs="*" if default else "+",
        default=list(default),
        choices=SEGMENTS[:-1],
        metavar="SEGMENT",
        help=f"{help_text}. Segments: {' '.join(SEGMENTS[:-1])}",
    )


def add_detour_argument(parser) -> None:
    """The ``--detour-probability P`` option of the commands that collect demonstrations."""
    parser.add_argument(
        "--detour-probability",
        type=float,
        default=0.0,
        metavar="P",
        help="fraction of demonstrations whose approach first goes above a decoy 3-6 cm beside "
        "the object, then across to it (corrective demonstrations; bilateral.task.Detour; "
        "default 0: straight to the object, the paper's operator)",
    )


def check_operator(
    out: Path, flow_through: tuple[str, ...], detour_probability: float = 0.0
) -> None:
    """ValueError if ``out`` already holds demonstrations of another ``flow_through`` or
    detour probability: one dataset, one way of moving. Unreadable episodes are left to
    :func:`summarise` (warned about and listed), not a reason to refuse."""
    episode_dir = out / "episodes"
    if not episode_dir.is_dir():
        return
    wanted = " ".join(flow_through)
    kinds = set()
    for path in list_episodes(episode_dir):
        try:
            attrs = read_episode_attrs(path)
        except EpisodeError:
            continue
        kinds.add((str(attrs.get("flow_through", "")), float(attrs.get("detour_probability", 0.0))))
    other = {flow for flow, _ in kinds} - {wanted}
    if other:
        raise ValueError(
            f"{episode_dir} holds demonstrations collected with flow_through "
            f"{sorted(other)} ('' = none), not {wanted!r}; collect into another directory"
        )
    detours = {p for _, p in kinds} - {float(detour_probability)}
    if detours:
        raise ValueError(
            f"{episode_dir} holds demonstrations collected with detour probability "
            f"{sorted(detours)}, not {float(detour_probability)}; collect into another directory"
        )


def collect(
    out: Path,
    positions,
    per_position: int,
    val_per_position: int,
    seed: int = 0,
    video: bool = False,
    progress: bool = True,
    stop=None,
    session=None,
    flow_through: tuple[str, ...] = (),
    detour: Detour = NO_DETOUR,
) -> dict:
    """Append ``per_position`` demonstrations at each of ``positions`` to ``out``; refuses (a
    ValueError, nothing written) to mix demonstrations of another ``flow_through`` or detour
    probability; CollectorBusy while another collector writes to ``out``."""
    detour.validate()
    with collector_lock(out):
        return _collect(
            out, positions, per_position, val_per_position, seed, video, progress, stop,
            session, flow_through, detour,
        )  # fmt: skip


def _collect(
    out, positions, per_position, val_per_position, seed, video, progress, stop, session,
    flow_through, detour,
) -> dict:  # fmt: skip
    from tqdm import tqdm

    from sim.render import AsyncCamera

    check_operator(out, flow_through, detour.probability)
    episode_dir = out / "episodes"
    episode_dir.mkdir(parents=True, exist_ok=True)
    session = session or BilateralSession()
    camera = AsyncCamera(session.scene.model, "policy", 64)
    jobs = plan_collection(positions, per_position, val_per_position)
    first = next_index(episode_dir)
    max_ticks = ticks(20.0)
    recorder = EpisodeRecorder(max_ticks)
    bar = tqdm(jobs, desc="collect", unit="demo", disable=not progress, dynamic_ncols=True)
    lifted = 0
    for i, (position, split) in enumerate(bar):
        episode_seed = seeds.episode_seed(seed, first + i)
        writer = None
        if video:
            from bilateral.video import EpisodeVideo

            (out / "videos").mkdir(exist_ok=True)
            writer = EpisodeVideo(out / "videos" / f"pending_{os.getpid()}_{i}.mp4")
        result = run_demonstration(
            session,
            camera,
            recorder,
            position,
            episode_seed,
            video=writer,
            stop=stop,
            flow_through=flow_through,
            detour=detour,
        )
        if result is None:  # stopped: the unfinished episode is dropped, finished ones stay
            camera.wait()
            if writer is not None:
                writer.abort()
            break
        result.episode.attrs["split"] = split
        path = write_episode(episode_dir, result.episode)
        if writer is not None:
            writer.finish(out / "videos" / path.with_suffix(".mp4").name)
        lifted += int(result.metrics["success_lifted"])
        bar.set_postfix(position=position, lifted=f"{lifted}/{i + 1}")
    camera.close()
    summary = summarise(out)
    write_json_atomic(out / "summary.json", summary)
    return summary


def print_summary(summary: dict, out: Path) -> None:
    total = summary["total"]
    print(
        f"{total['episodes']} episodes in {out / 'episodes'}: lifted {total['lifted']}, "
        f"placed {total['placed']}"
    )
    print(f"{'position':>9} {'episodes':>9} {'lifted':>7} {'placed':>7}")
    for position, s in sorted(summary["by_position"].items(), key=lambda kv: float(kv[0])):
        print(
            f"{float(position):>9.1f} {s['episodes']:>9} {s['lift_rate']:>7.0%} "
            f"{s['place_rate']:>7.0%}"
        )
    rows = summary["episodes"]
    if rows:
        err = np.mean([r["rms_position_error_rad"] for r in rows])
        force = np.mean([r["rms_force_sum_Nm"] for r in rows])
        print(
            f"mean RMS |theta_l - theta_f| {err:.4f} rad, mean RMS |tau_l + tau_f| {force:.3f} Nm"
        )
    print(f"summary: {out / 'summary.json'}")


def main(argv: list[str] | None = None) -> int:
    from bilateral.tasks import task_names
    from sim import GRID_POSITIONS
    from sim.scene import PositionError, grid_to_xy

    parser = argparse.ArgumentParser(
        prog="bilateral-collect",
        description="Collect teleoperated demonstrations (4-channel bilateral control, "
        "simulated operator) into one HDF5 file per episode.",
    )
    parser.add_argument(
        "--task",
        choices=task_names(),
        default="pick-place",
        help="what the operator demonstrates (bilateral.tasks; default pick-place)",
    )
    parser.add_argument(
        "--out",
        type=Path,
        required=True,
        help="dataset directory (episodes/ and summary.json); collect appends by design: "
        "existing episodes are kept and new ones added (no --force needed or offered)",
    )
    parser.add_argument(
        "--positions",
        type=float,
        nargs="+",
        help=f"object grid positions, within {GRID_POSITIONS[0]}..."
        f"{GRID_POSITIONS[-1]} (default: the paper's 0 1 2 3 4)",
    )
    parser.add_argument(
        "--heights",
        type=float,
        nargs="+",
        metavar="CM",
        help="--task wipe: the pad's heights [cm], each -1..5 (default 0 1 2 3 4)",
    )
    from bilateral.tasks.cli import add_points_argument

    add_points_argument(parser)
    parser.add_argument(
        "--rest-s",
        type=float,
        help="--task wipe: how long the operator holds still after its retreat [s] (default 0.4)",
    )
    parser.add_argument(
        "--park-rise-cm",
        type=float,
        help="--task wipe: the retreat ends this far above the start point [cm] (default 0: "
        "at the start; a pose apart tells a memoryless policy that the wipe is done)",
    )
    parser.add_argument(
        "--per-position",
        "--per-height",
        type=int,
        default=5,
        help="demonstrations per position or height (default 5)",
    )
    parser.add_argument(
        "--val-per-position",
        "--val-per-height",
        type=int,
        default=1,
        help="of those, how many are validation demonstrations (default 1)",
    )
    parser.add_argument("--seed", type=int, default=0, help="base seed of the variation")
    parser.add_argument(
        "--videos",
        action="store_true",
        help="also write OUT/videos/episode_NNNNN.mp4 of each demonstration (side view + "
        "camera); --video PATH elsewhere names one file",
    )
    add_flow_through_argument(
        parser,
        "segments whose end the operator's hand passes without stopping (default none: every "
        "segment ends at rest); 'approach' goes on from above the object into the descent",
    )
    add_detour_argument(parser)
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    from bilateral.link_cli import add_link_arguments, check_link_arguments, link_from_args

    add_link_arguments(parser)
    from bilateral.dynamixel.options import add_backend_arguments

    add_backend_arguments(parser)
    parser.add_argument(
        "--seconds",
        type=float,
        default=15.0,
        help="--backend dynamixel: length of each episode [s] (default 15; the person "
        "guides the leader meanwhile)",
    )
    parser.add_argument(
        "--camera",
        type=Path,
        help="--backend dynamixel: the frame file a camera process publishes into "
        "(bilateral.frames; bilateral-dynamixel serve --camera for the emulator); without "
        "it the frames are black",
    )
    args = parser.parse_args(argv)
    check_link_arguments(args, parser)
    if args.task != "pick-place":
        return _main_task(args, parser)
    if args.heights is not None or args.rest_s is not None or args.park_rise_cm is not None:
        parser.error("--heights, --rest-s and --park-rise-cm are for --task wipe")
    if args.points is not None:
        parser.error("--points: not for --task pick-place (its grid is --positions)")
    if args.positions is None:
        args.positions = [0.0, 1.0, 2.0, 3.0, 4.0]
    try:
        for p in args.positions:
            grid_to_xy(p)
    except PositionError as exc:
        parser.error(f"--positions: {exc}")
    if not 1 <= args.per_position <= MAX_PER_POSITION:
        parser.error(f"--per-position must be between 1 and {MAX_PER_POSITION}")
    if args.seed < 0:
        parser.error(f"--seed {args.seed}: expected >= 0")
    if not 0 <= args.val_per_position <= args.per_position:
        parser.error("--val-per-position must be between 0 and --per-position")
    if args.out.exists() and not args.out.is_dir():
        parser.error(f"--out {args.out} exists and is not a directory")
    detour = Detour(probability=args.detour_probability)
    try:
        detour.validate()
    except ValueError as exc:
        parser.error(f"--detour-probability: {exc}")
    try:
        check_operator(args.out, tuple(args.flow_through), detour.probability)
    except ValueError as exc:
        parser.error(f"--flow-through / --detour-probability: {exc}")

    from bilateral.signals import graceful_stop

    if args.backend == "dynamixel":
        return _main_hardware(args, parser)
    link, period, watchdog = link_from_args(args, parser)
    session = BilateralSession(link=link, watchdog=watchdog, link_period=period)
    try:
        with graceful_stop() as stop:
            summary = collect(
                args.out,
                args.positions,
                args.per_position,
                args.val_per_position,
                args.seed,
                args.videos,
                progress=not args.no_progress,
                stop=stop,
                session=session,
                flow_through=tuple(args.flow_through),
                detour=detour,
            )
    except (CollectorBusy, OSError) as exc:
        print(f"bilateral-collect: error: {exc}", file=sys.stderr)
        return 2
    finally:
        if link is not None:
            link.close()
    print_summary(summary, args.out)
    if stop():
        print(
            f"stopped by {stop.signal_name}: finished episodes are intact; the unfinished one "
            "was discarded",
            file=sys.stderr,
        )
        return 130
    return 0


def _main_task(args, parser) -> int:
    """``bilateral-collect --task NAME`` for a task other than pick-and-place
    (bilateral.tasks): the simulated operator at each point of the task's grid."""
    from bilateral.signals import graceful_stop
    from bilateral.tasks import get_task
    from bilateral.tasks.cli import task_points_and_options

    task = get_task(args.task)
    points, options = task_points_and_options(
        parser, args, task, "collect",
        refused=(("--videos", args.videos),
                 ("--flow-through", bool(args.flow_through)),
                 ("--detour-probability", args.detour_probability != 0.0),
                 ("--link", args.link != "local"),
                 ("--backend", args.backend != "sim")),
    )  # fmt: skip
    if not 1 <= args.per_position <= MAX_PER_POSITION:
        parser.error(f"--per-position must be between 1 and {MAX_PER_POSITION}")
    if not 0 <= args.val_per_position <= args.per_position:
        parser.error("--val-per-position must be between 0 and --per-position")
    if args.seed < 0:
        parser.error(f"--seed {args.seed}: expected >= 0")
    if args.out.exists() and not args.out.is_dir():
        parser.error(f"--out {args.out} exists and is not a directory")
    collect_task = task.resolve("collect")
    try:
        with graceful_stop() as stop:
            summary = collect_task(args.out, points, args.per_position, args.val_per_position,
                                   args.seed, not args.no_progress, stop, **options)  # fmt: skip
    except (CollectorBusy, OSError, ValueError) as exc:
        print(f"bilateral-collect: error: {exc}", file=sys.stderr)
        return 2
    done = sum(bool(row.get("success")) for row in summary["episodes"])
    print(f"{len(summary['episodes'])} episodes ({done} succeeded) in {args.out / 'episodes'}")
    if stop():
        print(f"stopped by {stop.signal_name}: finished episodes are intact", file=sys.stderr)
        return 130
    return 0


def _main_hardware(args, parser) -> int:
    from bilateral.collect_hardware import MAX_SECONDS, collect_hardware
    from bilateral.dynamixel.backend import DynamixelError
    from bilateral.dynamixel.options import config_from_args
    from bilateral.signals import graceful_stop

    if args.link != "local":
        parser.error("--backend dynamixel: the arms are local; --link is for the simulation")
    if not 0.1 <= args.seconds <= MAX_SECONDS:
        parser.error(f"--seconds {args.seconds}: expected 0.1..{MAX_SECONDS:.0f}")
    from bilateral.frames import FrameError, SharedFrameCamera

    config = config_from_args(args, parser)
    try:
        camera = SharedFrameCamera(args.camera) if args.camera is not None else None
        with graceful_stop() as stop:
            summary = collect_hardware(
                args.out, config, args.positions, args.per_position, args.seconds, stop, camera
            )
    except (CollectorBusy, DynamixelError, FrameError, OSError) as exc:
        print(f"bilateral-collect: error: {exc}", file=sys.stderr)
        return 2
    print(f"{summary['total']['episodes']} episodes in {args.out / 'episodes'}")
    if stop():
        print(f"stopped by {stop.signal_name}: the arms were shut down", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
