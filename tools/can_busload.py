"""Bus load of the leader-follower CAN layout (bilateral/codec.py) at a given rate.

    python tools/can_busload.py [--fd | --classic] [--rate 500] [--bitrate 1000000]
                                [--data-bitrate 5000000]

A layout "fits" at <= 70 % load (headroom for arbitration, error frames and other nodes).
"""

from __future__ import annotations

import argparse
import sys

from bilateral.codec import bus_load


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    kind = parser.add_mutually_exclusive_group()
    kind.add_argument("--fd", action="store_true", default=True, help="CAN-FD (default)")
    kind.add_argument("--classic", action="store_true", help="classic CAN, 8-byte frames")
    parser.add_argument("--rate", type=float, default=500.0, help="messages per second per arm")
    parser.add_argument("--bitrate", type=float, default=1e6, help="nominal bit rate [bit/s]")
    parser.add_argument(
        "--data-bitrate", type=float, default=5e6, help="CAN-FD data-phase bit rate [bit/s]"
    )
    args = parser.parse_args(argv)
    if args.rate <= 0 or args.bitrate <= 0 or args.data_bitrate <= 0:
        parser.error("rates must be positive")
    r = bus_load(not args.classic, args.rate, args.bitrate, args.data_bitrate)
    print(f"layout: {r['layout']} per message (24 values, session, epoch, tick, echo, checks)")
    print(
        f"rate: {r['rate_hz']:g} Hz per arm, both directions; bit rate "
        f"{args.bitrate / 1e6:g} Mbit/s"
        + ("" if args.classic else f", data phase {args.data_bitrate / 1e6:g} Mbit/s")
    )
    print(f"frame {r['frame_time_us']:.1f} us, message {r['message_time_us']:.1f} us")
    print(
        f"bus load {100 * r['bus_load']:.1f} %: {'fits' if r['fits'] else 'does NOT fit'} "
        "(limit 70 %)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
