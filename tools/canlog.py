"""Read a CAN bus log back (``--can-log FILE.asc|.blf`` of bilateral-collect / bilateral-run, or
any python-can log of this layout) and report what was on the bus.

    python tools/canlog.py FILE [--json OUT]

Per sender (leader, follower, policy): frames and messages, the message rate over the log's
timestamps, the gaps in the send ticks (messages lost before the bus: a sender sends every tick
on CAN-FD, every second tick on classic CAN) and messages out of order within an epoch; and the
frames the link's receiver would reject (unknown id, bad length, bad crc), by reason. CAN-FD
and classic frames are told apart by the frame's FD flag; a classic message counts once, at
its header part (part 8, which carries the tick and the epoch).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from bilateral.codec import (
    CLASSIC_HEAD,
    CLASSIC_PARTS,
    FOLLOWER,
    LEADER,
    POLICY,
    FrameCodec,
    LinkStats,
)

SENDERS = {LEADER: "leader", FOLLOWER: "follower", POLICY: "policy"}


def read_log(path: Path) -> dict:
    """Summary of a bus log (see the module docstring)."""
    import can

    fd_codec, classic_codec = FrameCodec(True), FrameCodec(False)
    rejected = LinkStats()
    per: dict[int, dict] = {}
    total = 0
    for frame in can.LogReader(str(path)):
        total += 1
        data = bytes(frame.data)
        if frame.is_fd:
            msg = fd_codec.decode_fd(frame.arbitration_id, data, rejected)
            if msg is None:
                continue
            sender, head, epoch, tick, period = msg.sender, True, msg.epoch, msg.tick, 1
        else:
            decoded = classic_codec.decode_part(frame.arbitration_id, data, rejected)
            if decoded is None:
                continue
            sender, _, part, signals, _ = decoded
            head, period = part == CLASSIC_HEAD, 2
            epoch, tick = signals.get("epoch"), signals.get("tick")
        s = per.setdefault(
            sender,
            {"frames": 0, "messages": 0, "gaps": 0, "out_of_order": 0, "t0": None, "t1": None},
        )
        s["frames"] += 1
        s["t0"] = frame.timestamp if s["t0"] is None else s["t0"]
        s["t1"] = frame.timestamp
        if not head:
            continue
        s["messages"] += 1
        last = s.get("last")
        if last is not None and last[0] == epoch:
            if tick <= last[1]:
                s["out_of_order"] += 1
                continue
            s["gaps"] += (tick - last[1]) // period - 1
        s["last"] = (epoch, tick)
    senders = {}
    for sender, s in sorted(per.items()):
        span = (s["t1"] - s["t0"]) if s["t0"] is not None else 0.0
        senders[SENDERS.get(sender, str(sender))] = {
            "frames": s["frames"],
            "messages": s["messages"],
            "rate_hz": (s["messages"] - 1) / span if span > 0 else None,
            "sequence_gaps": s["gaps"],
            "out_of_order": s["out_of_order"],
        }
    return {
        "file": str(path),
        "frames": total,
        "senders": senders,
        "rejected": dict(rejected.rejected),
        "classic_parts_per_message": CLASSIC_PARTS,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="canlog", description=__doc__.split("\n\n")[0])
    parser.add_argument("log", type=Path, help="bus log (.asc or .blf)")
    parser.add_argument("--json", type=Path, help="write the summary here")
    args = parser.parse_args(argv)
    if not args.log.is_file():
        parser.exit(2, f"canlog: error: {args.log}: no such file\n")
    try:
        summary = read_log(args.log)
    except Exception as exc:  # python-can's readers raise format-specific errors
        parser.exit(2, f"canlog: error: {args.log}: not a readable CAN log ({exc})\n")
    text = json.dumps(summary, indent=1)
    if args.json is not None:
        args.json.write_text(text + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
