"""``bilateral-view``: one recorded episode in the rerun viewer (https://rerun.io).

Everything an episode file holds, on one timeline ``time`` (seconds from the episode start):

==============================  ===========================================================
entity                          content
==============================  ===========================================================
``{arm}/theta`` ...             theta [rad], omega [rad/s], tau_res and tau_ref [Nm] of
``{arm}/tau_ref``               ``leader`` and ``follower``, one series per joint j0..j7, 500 Hz
``leader/operator_torque``      the simulated hand's torque on the leader [Nm]
``follower/camera``             the 64x64 policy camera, 50 Hz
``world/object``                the object's pose (box of the scene's object size)
``world/{arm}/tcp``             the tool point of each arm (Pinocchio forward kinematics,
                                decimated to 50 Hz), with its trail in ``world/{arm}/path``
``events/safety``               safety trips (arm, reason, joints), at their tick
``events/link``                 link events (trips, re-arms) when the run used a link
==============================  ===========================================================

Headless: ``--save FILE.rrd`` writes the recording (open it with ``rerun FILE.rrd``); without it
the viewer is spawned. Needs ``rerun-sdk`` (``pip install -e .[viewer]``).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from bilateral.storage import ARMS, SIGNALS, UNITS, Episode, EpisodeError, read_episode
from robot_model import spec
from robot_model.timing import CONTROL_PERIOD_S, TICKS_PER_FRAME
from sim.scene import LEADER_BASE, SceneConfig

TIMELINE = "time"
JOINT_NAMES = [f"j{j}" for j in range(spec.N_JOINTS)]


class ViewerUnavailable(RuntimeError):
    """rerun-sdk is not installed."""


def _rerun():
    try:
        import rerun as rr
    except ImportError as exc:
        raise ViewerUnavailable(
            "bilateral-view needs rerun-sdk: pip install -e .[viewer] (or pip install rerun-sdk)"
        ) from exc
    return rr


def log_episode(ep: Episode, name: str, tcp: bool = True) -> None:
    """Send one episode to the current rerun recording (see the module docstring)."""
    rr = _rerun()
    time = rr.TimeColumn(TIMELINE, duration=ep.time)
    signals = {"theta": ep.theta, "omega": ep.omega, "tau_res": ep.tau_res, "tau_ref": ep.tau_ref}
    for a, arm in enumerate(ARMS):
        for sig in SIGNALS:
            path = f"{arm}/{sig}"
            rr.log(
                path,
                rr.SeriesLines(names=[f"{n} [{UNITS[sig]}]" for n in JOINT_NAMES]),
                static=True,
            )
            rr.send_columns(
                path, indexes=[time], columns=rr.Scalars.columns(scalars=signals[sig][:, a])
            )
    rr.log(
        "leader/operator_torque",
        rr.SeriesLines(names=[f"{n} [Nm]" for n in JOINT_NAMES]),
        static=True,
    )
    rr.send_columns(
        "leader/operator_torque",
        indexes=[time],
        columns=rr.Scalars.columns(scalars=ep.operator_torque),
    )

    frames = ep.images
    rr.send_columns(
        "follower/camera",
        indexes=[rr.TimeColumn(TIMELINE, duration=ep.image_time)],
        columns=rr.Image.columns(buffer=frames.reshape(len(frames), -1)),
    )
    h, w, c = frames.shape[1:]
    rr.log(
        "follower/camera",
        rr.Image.from_fields(
            format=rr.components.ImageFormat(
                width=w, height=h, color_model="RGB", channel_datatype="U8"
            )
        ),
        static=True,
    )

    rr.log("world/object", rr.Boxes3D(half_sizes=[SceneConfig().object_half_size]), static=True)
    pose = ep.object_pose
    quat_xyzw = np.concatenate([pose[:, 4:7], pose[:, 3:4]], axis=1)  # storage is w first
    rr.send_columns(
        "world/object",
        indexes=[time],
        columns=rr.Transform3D.columns(translation=pose[:, :3], quaternion=quat_xyzw),
    )
    if tcp:
        _log_tcp(rr, ep)
    _log_events(rr, ep)
    rr.send_recording_name(name)


def _log_tcp(rr, ep: Episode) -> None:
    from robot_model.dynamics import ArmDynamics

    dyn = ArmDynamics()
    ticks = np.arange(0, ep.n_samples, TICKS_PER_FRAME)
    for a, arm in enumerate(ARMS):
        base = np.asarray(LEADER_BASE if arm == "leader" else (0.0, 0.0, 0.0))
        tcp = np.array([dyn.tcp_pose(ep.theta[k, a]).translation.copy() for k in ticks]) + base
        rr.send_columns(
            f"world/{arm}/tcp",
            indexes=[rr.TimeColumn(TIMELINE, duration=ep.time[ticks])],
            columns=rr.Points3D.columns(positions=tcp),
        )
        rr.log(f"world/{arm}/path", rr.LineStrips3D([tcp]), static=True)


def _log_events(rr, ep: Episode) -> None:
    period = CONTROL_PERIOD_S
    for event in ep.attrs.get("safety", {}).get("events", []):
        rr.set_time(TIMELINE, duration=event["tick"] * period)
        rr.log(
            "events/safety",
            rr.TextLog(
                f"{event['arm']}: {event['reason']} (joints {event['joints']})",
                level=rr.TextLogLevel.WARN,
            ),
        )
    for event in ep.attrs.get("link", {}).get("events", []):
        rr.set_time(TIMELINE, duration=event["tick"] * period)
        text = " ".join(f"{k}={v}" for k, v in event.items() if k != "tick")
        rr.log("events/link", rr.TextLog(text, level=rr.TextLogLevel.INFO))
    rr.reset_time()


def save_recording(episode: Path, out: Path, tcp: bool = True) -> None:
    """Write ``episode`` as a rerun recording ``out`` (.rrd)."""
    rr = _rerun()
    ep = read_episode(episode)
    stream = rr.RecordingStream("crane_x7_bilateral", recording_id=str(episode.resolve()))
    with stream:
        stream.save(out)
        log_episode(ep, episode.name, tcp)
    stream.flush()
    stream.disconnect()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="bilateral-view",
        description="Show a recorded episode in the rerun viewer: both arms' theta, omega, "
        "tau_res and tau_ref, the operator's torque, the camera, the object pose, the tool "
        "points and the safety and link events on one timeline.",
    )
    parser.add_argument("episode", type=Path, help="episode file (episode_NNNNN.h5)")
    parser.add_argument(
        "--save",
        type=Path,
        metavar="FILE.rrd",
        help="write the recording to this file instead of spawning the viewer "
        "(headless); open it later with `rerun FILE.rrd`",
    )
    parser.add_argument(
        "--no-tcp",
        action="store_true",
        help="leave out the tool points (skips the forward kinematics)",
    )
    parser.add_argument("--force", action="store_true", help="overwrite an existing --save file")
    args = parser.parse_args(argv)
    if args.save is not None:
        if args.save.suffix != ".rrd":
            parser.exit(2, f"bilateral-view: error: --save {args.save}: expected a .rrd file\n")
        if args.save.exists() and not args.force:
            parser.exit(
                2, f"bilateral-view: error: {args.save} exists; pass --force to overwrite\n"
            )
    try:
        if args.save is not None:
            partial = args.save.with_name(f".{args.save.name}.partial")
            save_recording(args.episode, partial, tcp=not args.no_tcp)
            partial.replace(args.save)
            print(f"wrote {args.save} ({args.save.stat().st_size / 1e6:.1f} MB)")
            return 0
        rr = _rerun()
        ep = read_episode(args.episode)
        rr.init("crane_x7_bilateral", spawn=True)
        log_episode(ep, args.episode.name, tcp=not args.no_tcp)
    except EpisodeError as exc:
        print(f"bilateral-view: error: {exc}", file=sys.stderr)
        return 2
    except ViewerUnavailable as exc:
        print(f"bilateral-view: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
