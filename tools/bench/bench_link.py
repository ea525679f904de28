"""Benchmark the leader-follower link and sweep the communication delay.

    python tools/bench/bench_link.py --json FILE [--force] [--max-delay-ms 50] [--step-ms 5]

- ``link_us_per_tick``: the extra cost per 2 ms tick of exchanging both arms' responses over
  CAN-FD on python-can's ``virtual`` bus, against the in-process link, measured on the whole
  bilateral loop in the same run (best of 3).
- the delay sweep: round-trip delays 0 .. 50 ms (half each way) on a teleoperated pick at
  position 2 and on a free-motion run; per delay: stable or not (no safety trip, no NaN,
  |theta_l - theta_f| < 0.2 rad), lifted, RMS tracking error and RMS force-sum error. The
  largest stable delay is reported beside the delay margin that tools/analyze_bilateral.py
  predicts for the same gains (the smallest over the joints).
- the jitter sweep (``--jitter``): a one-way delay of 6 ms with uniform jitter 0 .. 10 ms, the
  same pick and free motion; per jitter: stable, lifted, RMS errors, and how many frames the
  receivers rejected as stale or reordered (ordering is enforced: no older frame is applied)
  and the largest age of an applied command.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import argparse  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from bilateral.collect import CONTROLLED, run_demonstration  # noqa: E402
from bilateral.faults import Faults, FaultyLink
from bilateral.link import LocalLink
from bilateral.link_cli import make_link
from bilateral.operator import JointImpedanceOperator  # noqa: E402
from bilateral.recorder import EpisodeRecorder  # noqa: E402
from bilateral.session import BilateralSession  # noqa: E402
from bilateral.task import START_POSE  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))  # run from a checkout
from tools.bench.bench_output import add_output_flags, check_output, write_result  # noqa: E402


def tick_cost(seconds: float = 4.0, repeats: int = 3) -> dict:
    amplitude = np.array([0.3, 0.25, 0.0, 0.3, 0.4, 0.3, 0.4, 0.3])
    omega = np.divide(0.5, amplitude, out=np.zeros(8), where=amplitude > 0)

    def ref(t):
        return START_POSE + amplitude * np.sin(omega * t), amplitude * omega * np.cos(omega * t)

    n = int(seconds / 0.002)
    out = {}
    factories = {"in_process": lambda: None, "can_fd_virtual": lambda: make_link("can")}
    for name, factory in factories.items():
        best = np.inf
        for _ in range(repeats):
            link = factory()
            session = BilateralSession(link=link)
            session.reset(2.0, START_POSE, START_POSE)
            op = JointImpedanceOperator(ref)
            t0 = time.perf_counter()
            for _ in range(n):
                session.tick(op)
            best = min(best, (time.perf_counter() - t0) / n)
            if link is not None:
                link.close()
        out[name] = best * 1e6
    return {
        "loop_us_per_tick_in_process": out["in_process"],
        "loop_us_per_tick_can": out["can_fd_virtual"],
        "link_us_per_tick": out["can_fd_virtual"] - out["in_process"],
    }


def free_motion(link) -> dict:
    amplitude = np.array([0.4, 0.25, 0.0, 0.3, 0.4, 0.3, 0.4, 0.3])
    omega = np.divide(1.0, amplitude, out=np.zeros(8), where=amplitude > 0)

    def ref(t):
        return START_POSE + amplitude * np.sin(omega * t), amplitude * omega * np.cos(omega * t)

    session = BilateralSession(link=link)
    session.reset(2.0, START_POSE, START_POSE)
    op = JointImpedanceOperator(ref)
    err, worst = [], 0.0
    for _ in range(2500):
        session.tick(op)
        q = session.scene.true_angles()
        e = q[0, CONTROLLED] - q[1, CONTROLLED]
        if not np.all(np.isfinite(q)):
            return {"stable": False, "rms_tracking_rad": None}
        worst = max(worst, float(np.abs(e).max()))
        err.append(e)
    stable = worst < 0.2 and not session.controller.safety.events
    return {
        "stable": bool(stable),
        "rms_tracking_rad": float(np.sqrt(np.mean(np.square(err)))),
        "max_tracking_rad": worst,
    }


def sweep(max_delay_ms: float, step_ms: float) -> list[dict]:
    rows = []
    recorder = EpisodeRecorder(20 * 500)
    for rt in np.arange(0.0, max_delay_ms + 1e-9, step_ms):
        faults = Faults(delay_ms=rt / 2.0, seed=1)
        session = BilateralSession(link=FaultyLink(LocalLink(), faults))
        m = run_demonstration(session, None, recorder, 2.0, seed=9).metrics
        pick_stable = (not session.controller.safety.events) and m["rms_position_error_rad"] < 0.05
        free = free_motion(FaultyLink(LocalLink(), faults))
        rows.append(
            {
                "round_trip_ms": float(rt),
                "stable": bool(pick_stable and free["stable"]),
                "pick_lifted": m["success_lifted"],
                "pick_rms_tracking_rad": m["rms_position_error_rad"],
                "pick_rms_force_sum_Nm": m["rms_force_sum_Nm"],
                "free_rms_tracking_rad": free["rms_tracking_rad"],
                "safety_events": len(session.controller.safety.events),
            }
        )
    return rows


def jitter_sweep(delay_ms: float = 6.0, jitters=(0.0, 2.0, 4.0, 6.0, 8.0, 10.0)) -> list[dict]:
    from bilateral.link import FOLLOWER, LEADER, STALE

    rows = []
    recorder = EpisodeRecorder(20 * 500)
    for jitter in jitters:
        faults = Faults(delay_ms=delay_ms, jitter_ms=jitter, seed=1)
        session = BilateralSession(link=FaultyLink(LocalLink(), faults))
        m = run_demonstration(session, None, recorder, 2.0, seed=9).metrics
        pick_stable = (not session.controller.safety.events) and m["rms_position_error_rad"] < 0.05
        stats = session.link.stats
        sent = sum(stats[s].sent for s in (LEADER, FOLLOWER))
        stale = sum(stats[s].rejected.get(STALE, 0) for s in (LEADER, FOLLOWER))
        age = max(session.link_report()["applied_command_age_ticks"].values())
        free = free_motion(FaultyLink(LocalLink(), faults))
        rows.append(
            {
                "delay_ms": delay_ms,
                "jitter_ms": jitter,
                "stable": bool(pick_stable and free["stable"]),
                "pick_lifted": m["success_lifted"],
                "pick_rms_tracking_rad": m["rms_position_error_rad"],
                "pick_rms_force_sum_Nm": m["rms_force_sum_Nm"],
                "free_rms_tracking_rad": free["rms_tracking_rad"],
                "stale_rejected_fraction": stale / max(1, sent),
                "max_command_age_ms": 2.0 * age,
                "safety_events": len(session.controller.safety.events),
            }
        )
    return rows


def predicted_margin_ms() -> float:
    from bilateral.analysis import smallest_delay_margin_s
    from controllers.params import ControllerParams

    return 1e3 * smallest_delay_margin_s(ControllerParams.preset("simulation"))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="Benchmark the link and sweep the delay.")
    add_output_flags(parser)
    parser.add_argument("--max-delay-ms", type=float, default=50.0)
    parser.add_argument("--step-ms", type=float, default=5.0)
    parser.add_argument(
        "--jitter", action="store_true", help="only the jitter sweep (6 ms delay, 0-10 ms jitter)"
    )
    args = parser.parse_args(argv)
    check_output(parser, args.json, args.force)
    if args.jitter:
        rows = jitter_sweep()
        write_result(args.json, {"jitter_sweep": rows}, indent=1)
        print("jitter [ms] | stable | lifted | pick RMS [rad] | force RMS [Nm] | stale | age [ms]")
        for r in rows:
            print(
                f"{r['jitter_ms']:g} | {r['stable']} | {r['pick_lifted']} | "
                f"{r['pick_rms_tracking_rad']:.4f} | {r['pick_rms_force_sum_Nm']:.3f} | "
                f"{100 * r['stale_rejected_fraction']:.1f} % | {r['max_command_age_ms']:.0f}"
            )
        return 0
    result = tick_cost()
    rows = sweep(args.max_delay_ms, args.step_ms)
    stable = [r["round_trip_ms"] for r in rows if r["stable"]]
    largest = 0.0
    for r in rows:  # the largest delay below which every tested delay was stable
        if not r["stable"]:
            break
        largest = r["round_trip_ms"]
    result.update(
        {
            "delay_sweep": rows,
            "largest_stable_round_trip_ms": largest,
            "stable_delays_ms": stable,
            "analysis_delay_margin_ms": predicted_margin_ms(),
        }
    )
    write_result(args.json, result, indent=1)
    print(
        f"loop per tick: in-process {result['loop_us_per_tick_in_process']:.1f} us, CAN-FD "
        f"(virtual) {result['loop_us_per_tick_can']:.1f} us -> link cost "
        f"{result['link_us_per_tick']:.1f} us/tick"
    )
    print(
        f"{'RTT [ms]':>9} {'stable':>7} {'lifted':>7} {'pick RMS [rad]':>15} "
        f"{'force RMS [Nm]':>15} {'free RMS [rad]':>15}"
    )
    for r in rows:
        free = "-" if r["free_rms_tracking_rad"] is None else f"{r['free_rms_tracking_rad']:.4f}"
        print(
            f"{r['round_trip_ms']:>9.1f} {str(r['stable']):>7} {str(r['pick_lifted']):>7} "
            f"{r['pick_rms_tracking_rad']:>15.4f} {r['pick_rms_force_sum_Nm']:>15.3f} "
            f"{free:>15}"
        )
    print(
        f"largest stable round trip: {largest:.1f} ms; linear analysis predicts "
        f"{result['analysis_delay_margin_ms']:.1f} ms"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
