"""Soak test: teleoperated episodes back to back over the CAN link with faults, for N minutes.

    python tools/soak.py --minutes 60 --json results/soak/soak.json

Every episode is a full teleoperated pick-and-place (the simulated operator, a fresh grid
position and seed each time) in one long-lived session over CAN-FD (or classic CAN at 250 Hz,
``--classic``) on python-can's ``virtual`` bus, with delay, jitter, message loss and one outage
per episode (relative to its start); these act on whole messages (a classic message is ten
frames), so the counts below are of messages. ``--frame-loss`` also drops single frames on the
bus (with ``--classic``, one part of a message, which the receiver counts as an incomplete
message); those are counted as frames. The
watchdog re-arms link trips unattended (``rearm_after``), as an unattended run would. Reported
(JSON and a summary on stdout): episodes, success rate, NaN count in the recorded signals,
largest |torque| / clip, safety trips by reason, link timeouts and stale commands, messages
rejected by reason (stale or reordered, bad crc, ...), resyncs and bus errors, the applied
command's largest age, and the process's memory growth (resident set size, first episode ->
last). Progress every episode.
A tool, not a test: tests/test_link_safety.py runs it for a few seconds.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import argparse  # noqa: E402
import json  # noqa: E402
import resource  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from bilateral.storage import write_json_atomic  # noqa: E402


def rss_mb() -> float:
    """Current resident set size [MB] (Linux /proc; the peak from getrusage elsewhere)."""
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 1e6
    except OSError:
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e3


def soak(
    minutes: float, faults_kw: dict, seed: int = 0, progress: bool = True, fd: bool = True
) -> dict:
    from bilateral.collect import run_demonstration
    from bilateral.faults import Faults
    from bilateral.link import FOLLOWER, LEADER
    from bilateral.link_cli import make_link
    from bilateral.recorder import EpisodeRecorder
    from bilateral.session import (
        BUS_ERROR,
        LINK_TIMEOUT,
        STALE_COMMAND,
        BilateralSession,
        Watchdog,
    )
    from sim import GRID_POSITIONS

    faults = Faults(**faults_kw, seed=seed)
    link = make_link("can", fd=fd, faults=faults)
    session = BilateralSession(
        link=link,
        watchdog=Watchdog(10, rearm_after=25, max_age_ticks=25),
        link_period=1 if fd else 2,
    )
    recorder = EpisodeRecorder(20 * 500)
    clip = session.params.torque_clip
    rng = np.random.default_rng(seed)
    t_end = time.perf_counter() + 60.0 * minutes
    episodes, lifted, nan_count, worst = 0, 0, 0, 0.0
    trips: dict[str, int] = {}
    link_trips = {LINK_TIMEOUT: 0, STALE_COMMAND: 0, BUS_ERROR: 0}
    max_age = 0
    rss = []
    t0 = time.perf_counter()
    while time.perf_counter() < t_end or episodes == 0:
        position = float(rng.choice(GRID_POSITIONS))
        result = run_demonstration(session, None, recorder, position, int(rng.integers(1 << 30)))
        n = recorder.n
        episodes += 1
        lifted += bool(result.metrics["success_lifted"])
        signals = (
            recorder.theta[:n],
            recorder.omega[:n],
            recorder.tau_res[:n],
            recorder.tau_ref[:n],
        )
        nan_count += int(sum(np.count_nonzero(~np.isfinite(s)) for s in signals))
        worst = max(worst, float(np.max(np.abs(recorder.tau_ref[:n]) / clip)))
        for event in session.controller.safety.events:
            trips[event.reason] = trips.get(event.reason, 0) + 1
        for event in session.link_events:
            if event["event"] in link_trips:
                link_trips[event["event"]] += 1
        report = session.link_report()
        max_age = max(max_age, *report["applied_command_age_ticks"].values())
        rss.append(rss_mb())
        if progress:
            print(
                f"[{time.perf_counter() - t0:7.0f} s] episode {episodes}: position {position:g}, "
                f"lifted {result.metrics['success_lifted']}, trips {dict(trips)}",
                flush=True,
            )
    stats = link.report()
    rejected: dict[str, int] = {}
    for side in (LEADER, FOLLOWER):
        for reason, count in stats[str(side)]["rejected"].items():
            rejected[reason] = rejected.get(reason, 0) + count
    link.close()
    return {
        "transport": "CAN-FD" if fd else "classic CAN (250 Hz)",
        "minutes": (time.perf_counter() - t0) / 60.0,
        "faults": faults_kw,
        "seed": seed,
        "episodes": episodes,
        "success_rate": lifted / episodes,
        "nan_values": nan_count,
        "max_torque_over_clip": worst,
        "safety_trips_by_reason": trips,
        "link_trip_events": link_trips,
        "messages_rejected": rejected,
        "messages_sent": sum(stats[str(s)]["sent"] for s in (LEADER, FOLLOWER)),
        "messages_dropped_by_faults": sum(
            stats[str(s)]["dropped"] + stats[str(s)]["outage_dropped"] for s in (LEADER, FOLLOWER)
        ),
        "frames_lost_by_faults": sum(stats[str(s)]["frames_lost"] for s in (LEADER, FOLLOWER)),
        "resyncs": sum(stats[str(s)]["resyncs"] for s in (LEADER, FOLLOWER)),
        "bus_errors": sum(stats[str(s)]["bus_errors"] for s in (LEADER, FOLLOWER)),
        "max_command_age_ticks": int(max_age),
        "rss_mb": {"first": rss[0], "last": rss[-1], "growth": rss[-1] - rss[0]},
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="soak", description="Teleoperated episodes back to back over CAN with faults."
    )
    parser.add_argument("--minutes", type=float, required=True, help="wall time to run [min]")
    parser.add_argument("--json", type=Path, help="write the report here (never overwritten)")
    parser.add_argument("--delay-ms", type=float, default=4.0, help="one-way delay (default 4)")
    parser.add_argument("--jitter-ms", type=float, default=3.0, help="+- jitter (default 3)")
    parser.add_argument("--loss", type=float, default=2.0, help="message loss [%%] (default 2)")
    parser.add_argument(
        "--frame-loss",
        type=float,
        default=0.0,
        help="loss of single CAN frames [%%] (default 0): with --classic, one part of a message",
    )
    parser.add_argument(
        "--outage",
        type=float,
        nargs=2,
        default=(3.0, 0.05),
        metavar=("START_S", "DURATION_S"),
        help="one outage per episode (default 3.0 s for 0.05 s)",
    )
    parser.add_argument("--seed", type=int, default=0, help="fault and episode seed (>= 0)")
    parser.add_argument(
        "--classic", action="store_true", help="classic CAN at 250 Hz instead of CAN-FD"
    )
    parser.add_argument("--no-progress", action="store_true", help="no line per episode")
    args = parser.parse_args(argv)
    if not 0 < args.minutes <= 24 * 60:
        parser.error("--minutes must be > 0 and at most a day")
    if args.seed < 0:
        parser.error("--seed must be >= 0")
    if args.json is not None and args.json.exists():
        parser.exit(2, f"soak: error: {args.json} exists; choose another --json\n")
    faults = {
        "delay_ms": args.delay_ms,
        "jitter_ms": args.jitter_ms,
        "loss": args.loss / 100.0,
        "outages": (tuple(args.outage),),
    }
    if args.frame_loss:
        faults["frame_loss"] = args.frame_loss / 100.0
    try:
        from bilateral.faults import Faults

        Faults(**faults).validate()
    except ValueError as exc:
        parser.error(str(exc))
    result = soak(args.minutes, faults, args.seed, not args.no_progress, fd=not args.classic)
    text = json.dumps(result, indent=1)
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        write_json_atomic(args.json, result)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
