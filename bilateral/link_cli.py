"""The link and fault-injection options shared by the commands, and the link they build."""

from __future__ import annotations

from pathlib import Path

from bilateral.faults import Faults, FaultyLink
from bilateral.link import CanLink, Link, LocalLink
from bilateral.session import Watchdog
from robot_model.timing import ticks


def make_link(
    kind: str = "local",
    interface: str = "virtual",
    channel: str | None = None,
    fd: bool = True,
    faults: Faults | None = None,
    can_log: str | Path | None = None,
) -> Link:
    """``local`` or ``can`` (its frames recorded to ``can_log`` when given), optionally
    wrapped with fault injection."""
    if kind == "local":
        link: Link = LocalLink()
    elif kind == "can":
        import uuid

        link = CanLink(interface, channel or f"bilateral-{uuid.uuid4().hex[:8]}", fd, can_log)
    else:
        raise ValueError(f"unknown link {kind!r}; expected 'local' or 'can'")
    if faults is not None and (
        faults.delay_ms or faults.jitter_ms or faults.loss or faults.outages
    ):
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
        help="classic CAN frames (8 per message, sent at 250 Hz) instead of CAN-FD",
    )
    group.add_argument("--delay-ms", type=float, default=0.0, help="one-way delay [ms]")
    group.add_argument("--jitter-ms", type=float, default=0.0, help="+- uniform jitter [ms]")
    group.add_argument("--loss", type=float, default=0.0, help="frame loss [%%]")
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


def link_from_args(args, parser) -> tuple[Link | None, int, object]:
    """(link or None for the zero-cost in-process path, link period in ticks, watchdog)."""
    faults = Faults(
        args.delay_ms,
        args.jitter_ms,
        args.loss / 100.0,
        tuple((float(a), float(b)) for a, b in args.outage),
        args.fault_seed,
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
    injected = bool(faults.delay_ms or faults.jitter_ms or faults.loss or faults.outages)
    can_log = getattr(args, "can_log", None)
    if can_log is not None:
        if args.link != "can":
            parser.error("--can-log needs --link can")
        if can_log.suffix.lower() not in (".asc", ".blf"):
            parser.error(f"--can-log {can_log}: expected a .asc or .blf file")
        if can_log.exists():
            parser.exit(2, f"{parser.prog}: error: {can_log} exists; choose another --can-log\n")
    if args.link == "local" and not injected:
        return None, 1, watchdog
    try:
        link = make_link(
            args.link, args.can_interface, args.can_channel, not args.classic, faults, can_log
        )
    except Exception as exc:  # python-can raises interface-specific errors
        parser.exit(
            2,
            f"{parser.prog}: error: cannot open the CAN bus "
            f"({args.can_interface}, {args.can_channel}): {exc}\n",
        )
    return link, 2 if args.classic else 1, watchdog


def link_spec(args, parser) -> dict | None:
    """The link options as plain data (picklable: evaluation workers build their own link from
    it with :func:`link_from_spec`); None for the zero-cost in-process path."""
    if getattr(args, "can_log", None) is not None:
        parser.error("--can-log records one run: use it with bilateral-collect or bilateral-run")
    link, _, watchdog = link_from_args(args, parser)
    if link is None:
        return None
    link.close()
    return {
        "kind": args.link,
        "interface": args.can_interface,
        "fd": not args.classic,
        "faults": {
            "delay_ms": args.delay_ms,
            "jitter_ms": args.jitter_ms,
            "loss": args.loss / 100.0,
            "outages": [list(map(float, o)) for o in args.outage],
            "seed": args.fault_seed,
        },
        "watchdog": [watchdog.timeout_ticks, watchdog.rearm_after, watchdog.max_age_ticks],
    }


def link_from_spec(spec: dict) -> tuple[Link, tuple]:
    """A fresh link (its own virtual channel) and the watchdog tuple from :func:`link_spec`."""
    f = dict(spec["faults"])
    f["outages"] = tuple(tuple(o) for o in f["outages"])
    link = make_link(spec["kind"], spec["interface"], None, spec["fd"], Faults(**f))
    return link, tuple(spec["watchdog"])
