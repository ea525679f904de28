"""The command-line options of the hardware path, one vocabulary for bilateral-collect,
bilateral-replay's check, bilateral-run and bilateral-dynamixel: ``--backend sim|dynamixel``,
``--ports LEADER FOLLOWER``, ``--baud``, ``--calibration FILE``, ``--lockstep``."""

from __future__ import annotations

import argparse
from pathlib import Path

from bilateral.dynamixel import table as tb


def add_port_arguments(parser: argparse.ArgumentParser, ports_required: bool = False) -> None:
    parser.add_argument(
        "--ports",
        nargs=2,
        metavar=("LEADER", "FOLLOWER"),
        required=ports_required,
        help="the two USB-RS485 adapters, one per arm (e.g. /dev/ttyUSB0 /dev/ttyUSB1; "
        "bilateral-dynamixel serve prints the emulator's)",
    )
    add_baud_argument(parser)


def add_baud_argument(parser: argparse.ArgumentParser, what: str = "bus rate") -> None:
    parser.add_argument(
        "--baud",
        type=int,
        default=4_000_000,
        choices=sorted(tb.BAUD_RATES.values()),
        metavar="BPS",
        help=f"{what} [bit/s] (default 4000000: 500 Hz needs 3-4 Mbps, see BENCHMARKS.md)",
    )


def add_backend_arguments(parser: argparse.ArgumentParser) -> None:
    """``--backend`` and the options of the Dynamixel backend."""
    parser.add_argument(
        "--backend",
        choices=("sim", "dynamixel"),
        default="sim",
        help="the arms: the MuJoCo scene (default) or real Dynamixel servos (or the emulator "
        "of bilateral-dynamixel serve) over --ports",
    )
    add_port_arguments(parser)
    parser.add_argument(
        "--calibration",
        type=Path,
        help="calibration TOML of the arms (bilateral-dynamixel calibrate; default: raw 2048 "
        "is every joint's zero, directions +1, the lab's torque constants)",
    )
    parser.add_argument(
        "--lockstep",
        action="store_true",
        help="no 2 ms wall clock: the emulator's lockstep mode sets the pace (tests)",
    )


def config_from_args(args, parser: argparse.ArgumentParser):
    """A DynamixelConfig from the parsed options, or parser.error (exit 2) naming the option."""
    from bilateral.dynamixel.backend import DynamixelConfig, DynamixelError
    from bilateral.dynamixel.calibration import Calibration, CalibrationError

    if args.ports is None:
        parser.error("--backend dynamixel needs --ports LEADER FOLLOWER")
    try:
        calibration = Calibration.load(args.calibration) if args.calibration else Calibration()
        return DynamixelConfig(
            ports=tuple(args.ports),
            baud=args.baud,
            calibration=calibration,
            lockstep=bool(getattr(args, "lockstep", False)),
        )
    except (CalibrationError, DynamixelError) as exc:
        parser.error(f"--calibration/--ports: {exc}")
