"""The link and fault-injection options shared by the commands, and the link they build.

Every time option is checked before anything runs (finite, in range, exit 2 naming the flag):
the watchdog must cover at least two link periods (classic CAN sends every 2 ticks), and no
time option may exceed MAX_MS (a watchdog of 1e9 ms is a watchdog that is off)."""

from __future__ import annotations

import math
from pathlib import Path

from bilateral.acceptance import AUTONOMOUS, TELEOPERATION
from bilateral.faults import Faults, FaultyLink
from bilateral.link import CanLink, Link, LocalLink
from bilateral.session import Watchdog
from robot_model.timing import CONTROL_PERIOD_S, ticks

#: The largest watchdog, command age, delay or jitter a command line accepts [ms].
MAX_MS = 1000.0
MODES = {"teleoperation": TELEOPERATION, "autonomous": AUTONOMOUS}


def make_link(
    kind: str = "local",
    interface: str = "virtual",
    channel: str | None = None,
    fd: bool = True,
    faults: Faults | None = None,
    can_log: str | Path | None = None,
    session: int = 0,
    mode: str = "teleoperation",
) -> Link:
    """``local`` or ``can`` (its frames recorded to ``can_log`` when given), optionally
    wrapped with fault injection; ``mode`` says who may command the follower (the leader in
    teleoperation, the policy in autonomous mode), ``session`` is the rig's bus session."""
    allowed = MODES[mode]
    if kind == "local":
        link: Link = LocalLink(session=session, allowed=allowed)
    elif kind == "can":
        import uuid

        channel = channel or f"bilateral-{uuid.uuid4().hex[:8]}"
        link = CanLink(interface, channel, fd, can_log, session=session, allowed=allowed)
    else:
        raise ValueError(f"unknown link {kind!r}; expected 'local' or 'can'")
    if faults is not None and faults.injects():
        link = FaultyLink(link, faults)
    return link


def add_link_arguments(parser) -> None:
    """The link and fault-injection options shared by bilateral-collect and bilateral-run."""
    group = parser.add_argument_group("link (leader-follower or policy-follower exchange)")
    group.add_argument(
        "--link",
        choices=["local", "can"],
        default="local",
        help="in-process (default) or CAN through python-can",
    )
    group.add_argument(
        "--can-interface",
        default="virtual",
        help="python-can interface: virtual (default), socketcan, ...",
    )
    group.add_argument(
        "--can-channel", default=None, help="python-can channel (default: a fresh virtual channel)"
    )
    group.add_argument(
        "--classic",
        action="store_true",
        help="classic CAN frames (10 per message, sent at 250 Hz) instead of CAN-FD",
    )
    group.add_argument("--delay-ms", type=float, default=0.0, help="one-way delay [ms]")
    group.add_argument("--jitter-ms", type=float, default=0.0, help="+- uniform jitter [ms]")
    group.add_argument(
        "--loss", type=float, default=0.0, help="loss of whole messages [%%] (default 0)"
    )
    group.add_argument(
        "--frame-loss",
        type=float,
        default=0.0,
        help="loss of single CAN frames on the bus [%%] (default 0; needs --link can): with "
        "--classic one of a message's 10 parts, which leaves it incomplete",
    )
    group.add_argument(
        "--outage",
        type=float,
        nargs=2,
        action="append",
        default=[],
        metavar=("START_S", "DURATION_S"),
        help="link outage (repeatable)",
    )
    group.add_argument("--fault-seed", type=int, default=0, help="seed of the fault injection")
    group.add_argument(
        "--session-id",
        type=int,
        default=0,
        metavar="N",
        help="the rig's bus session 0-255 (default 0): frames of another session on the same "
        "bus are refused",
    )
    group.add_argument(
        "--can-log",
        type=Path,
        help="record every CAN frame to this file (.asc or .blf, python-can's loggers; "
        "read it back with tools/canlog.py); needs --link can",
    )
    group.add_argument(
        "--watchdog-ms",
        type=float,
        default=20.0,
        help="safe state after this long without a fresh frame (default 20)",
    )
    group.add_argument(
        "--max-age-ms",
        type=float,
        default=50.0,
        help="safe state when the applied command was sent longer ago than this (default 50)",
    )
    group.add_argument(
        "--rearm-after",
        type=int,
        default=None,
        help="unattended runs: leave a safe state caused by the link only (timeout, stale "
        "command) after N good frames; other trips always need an explicit re-arm",
    )


def check_link_arguments(args, parser) -> None:
    """The link options, before anything runs (exit 2 naming the flag): every time finite
    and in range, the watchdog at least two link periods, no ``--interpolate`` over a link."""
    period = 2 if args.classic else 1
    for flag, value, low in (
        ("--watchdog-ms", args.watchdog_ms, 0.0),
        ("--max-age-ms", args.max_age_ms, 0.0),
        ("--delay-ms", args.delay_ms, None),
        ("--jitter-ms", args.jitter_ms, None),
    ):
        if not math.isfinite(value) or value > MAX_MS:
            parser.error(f"{flag} {value}: expected a finite number of ms up to {MAX_MS:g}")
        if (low is None and value < 0) or (low is not None and value <= low):
            parser.error(f"{flag} {value}: expected {'>= 0' if low is None else '> 0'} ms")
    link_ms = period * CONTROL_PERIOD_S * 1e3
    if args.link != "local" and args.watchdog_ms < 2 * link_ms:
        parser.error(
            f"--watchdog-ms {args.watchdog_ms:g}: expected at least two link periods "
            f"({2 * link_ms:g} ms{' with --classic' if args.classic else ''})"
        )
    for start, duration in args.outage:
        if not (math.isfinite(start) and math.isfinite(duration)) or start < 0 or duration <= 0:
            parser.error(f"--outage {start} {duration}: expected a finite start >= 0 s and "
                         "duration > 0 s")  # fmt: skip
    for flag, value in (("--loss", args.loss), ("--frame-loss", args.frame_loss)):
        if not 0.0 <= value < 100.0 or not math.isfinite(value):
            parser.error(f"{flag} {value}: expected a percentage in [0, 100)")
    if args.frame_loss and args.link != "can":
        parser.error("--frame-loss drops CAN frames: it needs --link can")
    if not 0 <= args.session_id <= 255:
        parser.error(f"--session-id {args.session_id}: expected 0..255")
    if args.fault_seed < 0:
        parser.error(f"--fault-seed {args.fault_seed}: expected >= 0")
    if args.rearm_after is not None and args.rearm_after < 1:
        parser.error(f"--rearm-after {args.rearm_after}: expected >= 1 frame")
    if getattr(args, "interpolate", False) and args.link != "local":
        parser.error("--interpolate ramps the command in process; it cannot be used with --link")


def link_from_args(args, parser, mode: str = "teleoperation") -> tuple[Link | None, int, object]:
    """(link or None for the zero-cost in-process path, link period in ticks, watchdog)."""
    period = 2 if args.classic else 1
    check_link_arguments(args, parser)
    faults = Faults(
        args.delay_ms,
        args.jitter_ms,
        args.loss / 100.0,
        tuple((float(a), float(b)) for a, b in args.outage),
        args.fault_seed,
        args.frame_loss / 100.0,
    )
    try:
        faults.validate()
        watchdog = Watchdog(
            max(1, ticks(args.watchdog_ms * 1e-3)),
            args.rearm_after,
            max(1, ticks(args.max_age_ms * 1e-3)),
        )
    except ValueError as exc:
        parser.error(str(exc))
    injected = faults.injects()
    can_log = getattr(args, "can_log", None)
    if can_log is not None:
        if args.link != "can":
            parser.error("--can-log needs --link can")
        if can_log.suffix.lower() not in (".asc", ".blf"):
            parser.error(f"--can-log {can_log}: expected a .asc or .blf file")
        if can_log.exists():
            parser.exit(2, f"{parser.prog}: error: {can_log} exists; choose another --can-log\n")
    if args.link == "local" and not injected and args.session_id == 0:
        return None, 1, watchdog
    try:
        link = make_link(
            args.link, args.can_interface, args.can_channel, not args.classic, faults, can_log,
            args.session_id, mode,
        )  # fmt: skip
    except Exception as exc:  # python-can raises interface-specific errors
        parser.exit(
            2,
            f"{parser.prog}: error: cannot open the CAN bus "
            f"({args.can_interface}, {args.can_channel}): {exc}\n",
        )
    return link, period, watchdog


def link_spec(args, parser) -> dict | None:
    """The link options as plain data (picklable: evaluation workers build their own link from
    it with :func:`link_from_spec`); None for the zero-cost in-process path."""
    if getattr(args, "can_log", None) is not None:
        parser.error("--can-log records one run: use it with bilateral-collect or bilateral-run")
    link, _, watchdog = link_from_args(args, parser, mode="autonomous")
    if link is None:
        return None
    link.close()
    faults = {
        "delay_ms": args.delay_ms,
        "jitter_ms": args.jitter_ms,
        "loss": args.loss / 100.0,
        "outages": [list(map(float, o)) for o in args.outage],
        "seed": args.fault_seed,
    }
    if args.frame_loss:  # absent when off: cached rollouts from before it stay resumable
        faults["frame_loss"] = args.frame_loss / 100.0
    return {
        "kind": args.link,
        "interface": args.can_interface,
        "fd": not args.classic,
        "session": args.session_id,
        "faults": faults,
        "watchdog": [watchdog.timeout_ticks, watchdog.rearm_after, watchdog.max_age_ticks],
    }


def link_from_spec(spec: dict) -> tuple[Link, tuple]:
    """A fresh link (its own virtual channel) and the watchdog tuple from :func:`link_spec`."""
    f = dict(spec["faults"])
    f["outages"] = tuple(tuple(o) for o in f["outages"])
    link = make_link(
        spec["kind"], spec["interface"], None, spec["fd"], Faults(**f),
        session=spec.get("session", 0), mode="autonomous",
    )  # fmt: skip
    return link, tuple(spec["watchdog"])
