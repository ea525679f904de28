"""``bilateral-dynamixel``: the hardware path's own commands.

- ``serve``: two emulated arms on pseudo-terminals (bilateral.dynamixel.emulator); prints the
  two ports for ``--ports`` of bilateral-collect and bilateral-run; SIGINT/SIGTERM end it and
  write ``--report``.
- ``scan``: ping servos 1-20 on each port, read model, firmware and the limits.
- ``calibrate``: with torque off and the arms held at the start pose, read the raw positions
  and write the offsets of a calibration TOML.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
from pathlib import Path

from bilateral.dynamixel import table as tb
from bilateral.dynamixel.options import add_baud_argument, add_port_arguments

LIMIT_REGISTERS = (
    "operating_mode",
    "return_delay_time",
    "current_limit",
    "max_position_limit",
    "min_position_limit",
    "temperature_limit",
    "max_voltage_limit",
    "min_voltage_limit",
    "bus_watchdog",
    "hardware_error_status",
)


def parse_fault(text: str):
    """KIND:ARM:SERVO:START[:TICKS] -> Fault (ValueError naming what is wrong)."""
    from bilateral.dynamixel.servo import Fault

    parts = text.split(":")
    if not 4 <= len(parts) <= 5:
        raise ValueError(f"--fault {text!r}: expected KIND:ARM:SERVO:START[:TICKS]")
    try:
        numbers = [int(p) for p in parts[1:]]
    except ValueError:
        raise ValueError(f"--fault {text!r}: ARM, SERVO, START and TICKS are integers") from None
    return Fault(parts[0], *numbers)


def _serve(args, parser) -> int:
    from bilateral.dynamixel.emulator import EmulatedPair, EmulatorConfig
    from bilateral.storage import write_json_atomic

    try:
        faults = tuple(parse_fault(f) for f in args.fault)
        config = EmulatorConfig(
            lockstep=args.lockstep,
            baud=args.baud,
            positions=tuple(args.positions),
            seed=args.seed,
            operator=not args.no_operator,
            faults=faults,
            camera=args.camera,
        )
        if args.mount:
            from bilateral.dynamixel.calibration import Calibration

            config.mount = Calibration.load(args.mount)
    except ValueError as exc:
        parser.error(str(exc))
    emulator = EmulatedPair(config)
    stopped = []

    def _stop(signum, _frame) -> None:
        stopped.append(signum)

    signal.signal(signal.SIGINT, _stop)
    signal.signal(signal.SIGTERM, _stop)
    info = {"ports": emulator.ports, "lockstep": args.lockstep, "baud": args.baud}
    if args.ports_file:
        write_json_atomic(args.ports_file, info)
    print(f"emulated leader on {emulator.ports[0]}, follower on {emulator.ports[1]}", flush=True)
    print(
        f"  try: bilateral-collect --backend dynamixel --ports {' '.join(emulator.ports)}"
        f"{' --lockstep' if args.lockstep else ''} --out demos_hw",
        flush=True,
    )
    try:
        emulator.serve(lambda: bool(stopped))
    finally:
        if args.report:
            write_json_atomic(args.report, emulator.report())
        emulator.close()
    return 0


def _scan(args, parser) -> int:
    import dynamixel_sdk as sdk

    ph = sdk.PacketHandler(2.0)
    found_any = False
    for name, device in zip(("leader", "follower"), args.ports, strict=True):
        port = sdk.PortHandler(device)
        try:
            if not port.openPort() or not port.setBaudRate(args.baud):
                print(f"{name} {device}: cannot open at {args.baud} bit/s", file=sys.stderr)
                continue
        except Exception as exc:  # pyserial raises SerialException for a missing device
            print(f"{name} {device}: cannot open ({exc})", file=sys.stderr)
            continue
        print(f"{name} {device} at {args.baud} bit/s")
        for servo_id in range(1, 21):
            model, comm, error = ph.ping(port, servo_id)
            if comm != sdk.COMM_SUCCESS:
                continue
            found_any = True
            values = {}
            for reg in LIMIT_REGISTERS:
                r = tb.BY_NAME[reg]
                fn = {1: ph.read1ByteTxRx, 2: ph.read2ByteTxRx, 4: ph.read4ByteTxRx}[r.size]
                value, comm, _ = fn(port, servo_id, r.address)
                values[reg] = value if comm == sdk.COMM_SUCCESS else None
            expected = ""
            if servo_id in tb.SERVO_IDS:
                want = tb.SERVO_MODELS[tb.SERVO_IDS.index(servo_id)]
                expected = "" if want == model else f" (expected {tb.MODEL_NAMES[want]})"
            label = tb.MODEL_NAMES.get(model, f"model {model}")
            print(f"  id {servo_id}: {label}{expected} " + json.dumps(values))
        port.closePort()
    return 0 if found_any else 1


def _calibrate(args, parser) -> int:
    import dynamixel_sdk as sdk
    import numpy as np

    from bilateral.dynamixel.calibration import Calibration, CalibrationError, calibrate_offsets
    from bilateral.task import START_POSE

    if args.out.exists() and not args.force:
        parser.error(f"--out {args.out} exists; pass --force to overwrite")
    try:
        base = Calibration.load(args.base) if args.base else Calibration()
    except CalibrationError as exc:
        parser.error(f"--base: {exc}")
    ph = sdk.PacketHandler(2.0)
    arms = []
    for arm, device in enumerate(args.ports):
        port = sdk.PortHandler(device)
        if not port.openPort() or not port.setBaudRate(args.baud):
            print(f"bilateral-dynamixel: error: cannot open {device}", file=sys.stderr)
            return 2
        raw = []
        for servo_id in tb.SERVO_IDS:
            value, comm, _ = ph.read4ByteTxRx(
                port, servo_id, tb.BY_NAME["present_position"].address
            )
            if comm != sdk.COMM_SUCCESS:
                print(
                    f"bilateral-dynamixel: error: {device} servo {servo_id}: "
                    f"{ph.getTxRxResult(comm)}",
                    file=sys.stderr,
                )
                return 2
            raw.append(tb.decode(tb.encode(value, 4), True))
        port.closePort()
        arms.append(calibrate_offsets(np.array(raw), START_POSE, base.arms[arm]))
    calibration = Calibration((arms[0], arms[1]))
    calibration.save(args.out)
    print(f"wrote {args.out}: offsets at the start pose {START_POSE.round(4).tolist()} rad")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="bilateral-dynamixel",
        description="The real arms' commands: serve an emulated pair, scan the buses, calibrate.",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    serve = sub.add_parser("serve", help="two emulated arms on pseudo-terminals")
    add_baud_argument(serve, "the wire model's rate")
    serve.add_argument(
        "--lockstep",
        action="store_true",
        help="physics advances when both arms' Goal Current writes arrived "
        "(default: real time, 2 ms steps, wire time modelled)",
    )
    serve.add_argument(
        "--positions",
        type=float,
        nargs="+",
        default=[2.0],
        help="object grid positions of successive episodes (default 2)",
    )
    serve.add_argument("--seed", type=int, default=0, help="seed of the first episode's operator")
    serve.add_argument("--no-operator", action="store_true", help="no scripted hand on the leader")
    serve.add_argument(
        "--mount",
        type=Path,
        help="calibration TOML of the emulated servos' true mounting (default: "
        "raw 2048 at every joint's zero)",
    )
    serve.add_argument(
        "--fault",
        action="append",
        default=[],
        metavar="KIND:ARM:SERVO:START[:TICKS]",
        help="inject a fault (kinds: drop late bad_crc stray silent overload brownout "
        "watchdog; ARM 0 leader, 1 follower; START in physics ticks); repeatable",
    )
    serve.add_argument(
        "--camera",
        type=Path,
        help="publish the scene's 64x64 policy camera into this frame file at 50 Hz "
        "(bilateral.frames; e.g. /dev/shm/crane_x7_camera) for bilateral-run --camera",
    )
    serve.add_argument("--ports-file", type=Path, help="write the two port names here (JSON)")
    serve.add_argument("--report", type=Path, help="write the emulator's report here at exit")
    scan = sub.add_parser("scan", help="ping servos 1-20 on each port; read models and limits")
    add_port_arguments(scan, ports_required=True)
    cal = sub.add_parser("calibrate", help="offsets from the arms held at the start pose")
    add_port_arguments(cal, ports_required=True)
    cal.add_argument("--out", type=Path, required=True, help="calibration TOML to write")
    cal.add_argument("--base", type=Path, help="calibration whose directions and constants to keep")
    cal.add_argument("--force", action="store_true", help="overwrite --out")
    args = parser.parse_args(argv)
    if args.command == "serve" and args.seed < 0:
        parser.error(f"--seed {args.seed}: expected >= 0")
    return {"serve": _serve, "scan": _scan, "calibrate": _calibrate}[args.command](args, parser)


if __name__ == "__main__":
    sys.exit(main())
