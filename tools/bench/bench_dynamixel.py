"""Benchmark the hardware path against the emulator (bilateral-dynamixel serve, a subprocess).

    python tools/bench/bench_dynamixel.py --json FILE [--force] [--ticks 2500]

- lockstep: bilateral ticks per second through dynamixel-sdk and the emulated servos (both
  arms, one Sync Read and one Sync Write each per tick), against the simulation backend in the
  same run;
- real time at 1, 3 and 4 Mbps (the emulator's wire model): the 2 ms period's mean, p99 and
  max, overruns, missed deadlines and missed reads;
- the predicted hardware time per tick from the bus arithmetic of
  docs/reference/dynamixel.md (bytes, 10 bits each, plus the USB latency timer).

The emulator and the host share this machine's cores: the real-time figures bound what an
idle two-core host shows, not what the real servos do (that is the prediction).
"""

from __future__ import annotations

import argparse
import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from bilateral.dynamixel.backend import DynamixelArms, DynamixelConfig, shutdown  # noqa: E402
from bilateral.session import BilateralSession  # noqa: E402
from tools.bench.bench_output import add_output_flags, check_output, write_result  # noqa: E402

SERVOS = 8
BLOCK = 10


def predicted_tick_ms(baud: int, latency_ms: float = 1.0) -> dict:
    """Per arm (one adapter each, both arms overlapped): Sync Read instruction 14 + n bytes,
    n replies of 11 + 10 bytes, Sync Write 14 + n x 3 bytes; 10 bits per byte."""
    read_bytes = 14 + SERVOS + SERVOS * (11 + BLOCK)
    write_bytes = 14 + SERVOS * 3
    wire = 10.0 * (read_bytes + write_bytes) / baud * 1e3
    return {
        "bytes_per_arm": read_bytes + write_bytes,
        "wire_ms": round(wire, 3),
        "with_latency_timer_ms": round(wire + latency_ms, 3),
    }


def serve(tmp: Path, *args: str):
    ports_file = tmp / "ports.json"
    ports_file.unlink(missing_ok=True)
    cmd = [
        sys.executable,
        "-m",
        "bilateral.dynamixel.cli",
        "serve",
        "--ports-file",
        str(ports_file),
    ]
    proc = subprocess.Popen([*cmd, "--no-operator", *args], cwd=ROOT, stdout=subprocess.DEVNULL)
    for _ in range(400):
        if ports_file.exists():
            return proc, json.loads(ports_file.read_text())["ports"]
        time.sleep(0.05)
    proc.kill()
    raise SystemExit("bench_dynamixel: the emulator did not start")


def run(ports, ticks: int, lockstep: bool, baud: int = 4_000_000) -> dict:
    arms = DynamixelArms(DynamixelConfig(ports=tuple(ports), lockstep=lockstep, baud=baud))
    arms.clock.record = True
    arms.open()
    session = BilateralSession(arms=arms)
    session.reset()
    start = time.perf_counter()
    for _ in range(ticks):
        session.tick()
    elapsed = time.perf_counter() - start
    shutdown(session, hold_s=0.1)
    periods = np.array(arms.clock.periods[1:]) * 1e3
    out = {"ticks": ticks, "ticks_per_s": round(ticks / elapsed, 1), **arms.report()["counts"]}
    if not lockstep and periods.size:
        out.update(
            period_mean_ms=round(float(periods.mean()), 4),
            period_p99_ms=round(float(np.percentile(periods, 99)), 4),
            period_max_ms=round(float(periods.max()), 4),
            overruns=arms.clock.overruns,
            missed_deadlines=arms.clock.missed,
        )
    return out


def sim_ticks_per_s(ticks: int) -> float:
    session = BilateralSession()
    session.reset()
    start = time.perf_counter()
    for _ in range(ticks):
        session.tick()
    return round(ticks / (time.perf_counter() - start), 1)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    add_output_flags(parser)
    parser.add_argument("--ticks", type=int, default=2500, help="ticks per case (default 2500)")
    args = parser.parse_args(argv)
    check_output(parser, args.json, args.force)
    if not 100 <= args.ticks <= 100_000:
        parser.error("--ticks must lie in 100..100000")
    tmp = args.json.parent / f".bench_dynamixel_{args.json.stem}"
    tmp.mkdir(parents=True, exist_ok=True)
    result = {"sim_ticks_per_s": sim_ticks_per_s(args.ticks)}
    proc, ports = serve(tmp, "--lockstep")
    try:
        result["lockstep"] = run(ports, args.ticks, lockstep=True)
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.wait(10)
    result["real_time"] = {}
    for baud in (1_000_000, 3_000_000, 4_000_000):
        proc, ports = serve(tmp, "--baud", str(baud))
        try:
            result["real_time"][str(baud)] = run(ports, args.ticks, lockstep=False, baud=baud)
        finally:
            proc.send_signal(signal.SIGTERM)
            proc.wait(10)
        result["real_time"][str(baud)]["predicted_hardware"] = predicted_tick_ms(baud)
        print(baud, result["real_time"][str(baud)], flush=True)
    write_result(args.json, result)
    print(json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
