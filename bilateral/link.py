"""The leader-follower link: each side's response (theta, omega, tau^res) crosses it every tick.

Implementations share one interface (:class:`Link`): ``send(side, tick, message)`` from one
side, ``receive(side, tick)`` -> the newest fresh message for that side (or None).

- :class:`LocalLink`: in process, delivered in the same tick, no copies beyond the message.
- :class:`CanLink`: python-can, any interface (``virtual`` in tests, ``socketcan`` on a bus).
  CAN-FD by default; classic CAN with the layout below at a rate it can carry.
- :class:`FaultyLink`: wraps any link with seeded fault injection: fixed delay, jitter, frame
  loss and outages.

Frame layout (documented for other tools, see :class:`FrameCodec`)
-------------------------------------------------------------------
Arbitration IDs (11 bit): ``0x100 | sender << 4 | part`` with sender 0 = leader, 1 = follower,
2 = policy (autonomous command); part 0 for CAN-FD, 0..7 for classic CAN.
Values: theta int16 at 1e-4 rad (+-3.2767 rad), omega int16 at 1e-3 rad/s (+-32.767 rad/s),
tau^res int16 at 1e-3 Nm (+-32.767 Nm), little endian, joints 0-7.

- CAN-FD (64 bytes): seq u16 | tick u32 | theta[8] | omega[8] | tau[8] (i16) | flags u8
  (bit 0: the sender is in its safe state) | reserved 5 | CRC-32 u32 over bytes 0..59.
- Classic CAN (8 frames of 8 bytes): seq (5 bits) << 3 | part (3 bits) | three i16 values
  (values 3 part .. 3 part + 2 of the 24 in the order theta, omega, tau) | CRC-8 over bytes
  0..6. A message is accepted only when all 8 parts with the same seq arrived intact. Classic
  CAN cannot carry this at 500 Hz in both directions (tools/can_busload.py): run it at 250 Hz
  (``link_period=2``), the receiver holding the last command in between.

Ordering and freshness: the sequence number and the tick are stamped when the sender hands a
message to the link (:meth:`Link.send`), before any fault injection, so a message that a delay or
jitter overtakes keeps its older stamp. Every receiver (in process and CAN) rejects a message that
is not newer than the last one it accepted (``rejected["stale or reordered"]``) and reports how
old the accepted ones were (``age_ticks``: receive tick - send tick). Non-finite values are
refused at the sender (:class:`NonFiniteMessage`) instead of being quantised.

The receiver also rejects (and counts) frames with an unknown ID, a bad length or a bad
integrity check. :meth:`Link.reset` (called by the session's reset) drops everything in flight,
so no frame of one episode reaches the next.
"""

from __future__ import annotations

import struct
import zlib
from collections import deque
from dataclasses import dataclass, field

import numpy as np

LEADER, FOLLOWER, POLICY = 0, 1, 2
BASE_ID = 0x100
SCALE = np.repeat([1e-4, 1e-3, 1e-3], 8)  # theta, omega, tau per LSB
_FD_HEAD = struct.Struct("<HI")
_FD_SIZE = 64
_CLASSIC_PARTS = 8
#: Message flag bits.
FLAG_SAFE = 1  # the sender is in its safe state: its force is not a command for the peer
STALE = "stale or reordered"


class NonFiniteMessage(ValueError):
    """A message with NaN/Inf values was handed to a link (refused, not sent)."""


@dataclass
class Message:
    """One side's response at a tick (or a policy command)."""

    sender: int
    seq: int
    tick: int
    values: np.ndarray  # (24,) theta[8], omega[8], tau[8] in SI units
    flags: int = 0  # FLAG_SAFE

    @property
    def theta(self) -> np.ndarray:
        return self.values[:8]

    @property
    def omega(self) -> np.ndarray:
        return self.values[8:16]

    @property
    def tau(self) -> np.ndarray:
        return self.values[16:]


@dataclass
class LinkStats:
    sent: int = 0
    received: int = 0
    rejected: dict = field(default_factory=dict)
    dropped: int = 0  # by fault injection
    outage_dropped: int = 0
    max_age_ticks: int = 0  # oldest accepted message (receive tick - send tick)
    _age_sum: int = 0
    _aged: int = 0

    def reject(self, reason: str) -> None:
        self.rejected[reason] = self.rejected.get(reason, 0) + 1

    def age(self, ticks: int) -> None:
        self.max_age_ticks = max(self.max_age_ticks, ticks)
        self._age_sum += ticks
        self._aged += 1

    def as_dict(self) -> dict:
        return {
            "sent": self.sent,
            "received": self.received,
            "rejected": dict(self.rejected),
            "dropped": self.dropped,
            "outage_dropped": self.outage_dropped,
            "age_ticks": {
                "max": self.max_age_ticks,
                "mean": self._age_sum / self._aged if self._aged else None,
            },
        }


def _crc8(data: bytes) -> int:
    crc = 0
    for byte in data:  # CRC-8/SMBUS, polynomial 0x07
        crc ^= byte
        for _ in range(8):
            crc = ((crc << 1) ^ 0x07) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
    return crc


class FrameCodec:
    """Encode and decode :class:`Message` as CAN frames (see the module docstring)."""

    def __init__(self, fd: bool = True) -> None:
        self.fd = fd

    @staticmethod
    def quantise(values: np.ndarray) -> np.ndarray:
        q = np.round(np.asarray(values, float) / SCALE)
        return np.clip(q, -32768, 32767).astype("<i2")

    def encode(self, msg: Message) -> list[tuple[int, bytes]]:
        if not np.isfinite(msg.values).all():
            raise NonFiniteMessage(
                f"message of sender {msg.sender} at tick {msg.tick} has non-finite values "
                f"at {np.flatnonzero(~np.isfinite(msg.values)).tolist()}; not encoded"
            )
        q = self.quantise(msg.values)
        if self.fd:
            body = _FD_HEAD.pack(msg.seq & 0xFFFF, msg.tick & 0xFFFFFFFF) + q.tobytes()
            body += bytes([msg.flags & 0xFF])
            body += bytes(_FD_SIZE - 4 - len(body))
            return [(BASE_ID | msg.sender << 4, body + struct.pack("<I", zlib.crc32(body)))]
        frames = []
        for part in range(_CLASSIC_PARTS):
            head = (msg.seq & 0x1F) << 3 | part  # 5-bit sequence number, 3-bit part index
            body = bytes([head]) + q[3 * part : 3 * part + 3].tobytes()
            frames.append((BASE_ID | msg.sender << 4 | part, body + bytes([_crc8(body)])))
        return frames

    def decode_fd(self, arbitration_id: int, data: bytes, stats: LinkStats):
        """(sender, seq, tick, values, flags) or None (counted in ``stats``)."""
        if arbitration_id & ~0x3F != BASE_ID or arbitration_id & 0xF:
            stats.reject("unknown id")
            return None
        if len(data) != _FD_SIZE:
            stats.reject("bad length")
            return None
        if struct.unpack("<I", data[-4:])[0] != zlib.crc32(data[:-4]):
            stats.reject("bad crc")
            return None
        seq, tick = _FD_HEAD.unpack_from(data)
        q = np.frombuffer(data, "<i2", 24, _FD_HEAD.size)
        flags = data[_FD_HEAD.size + 48]
        return (arbitration_id >> 4) & 0x3, seq, tick, q * SCALE, flags

    def decode_classic(self, arbitration_id: int, data: bytes, stats: LinkStats):
        """(sender, seq, part, q3) or None."""
        part = arbitration_id & 0xF
        if arbitration_id & ~0x3F != BASE_ID or part >= _CLASSIC_PARTS:
            stats.reject("unknown id")
            return None
        if len(data) != 8:
            stats.reject("bad length")
            return None
        if _crc8(data[:7]) != data[7] or data[0] & 0x7 != part:
            stats.reject("bad crc")
            return None
        return (arbitration_id >> 4) & 0x3, data[0] >> 3, part, np.frombuffer(data, "<i2", 3, 1)


class Link:
    """Interface. ``receiver`` is the receiving side (LEADER or FOLLOWER).

    Subclasses implement :meth:`transmit` (put a stamped message on the medium) and
    :meth:`receive`; stamping, the freshness check and the statistics are shared."""

    stats: dict[int, LinkStats]

    def __init__(self) -> None:
        self._seq = {LEADER: 0, FOLLOWER: 0, POLICY: 0}
        self._last: dict[tuple[int, int], int] = {}  # (receiver, sender) -> last accepted seq
        self.stats = {LEADER: LinkStats(), FOLLOWER: LinkStats()}

    def stamp(self, sender: int, tick: int, values: np.ndarray, flags: int = 0) -> Message:
        """The message as the sender hands it over: next sequence number, send tick.

        Raises :class:`NonFiniteMessage` for NaN/Inf values (nothing is sent)."""
        values = np.array(values, dtype=float)
        if not np.isfinite(values).all():
            raise NonFiniteMessage(
                f"message of sender {sender} at tick {tick} has non-finite values at "
                f"{np.flatnonzero(~np.isfinite(values)).tolist()}; not sent"
            )
        self._seq[sender] += 1
        return Message(sender, self._seq[sender], tick, values, flags)

    def send(self, sender: int, tick: int, values: np.ndarray, flags: int = 0) -> None:
        self.transmit(self.stamp(sender, tick, values, flags))

    def transmit(self, msg: Message) -> None:
        raise NotImplementedError

    def receive(self, receiver: int, tick: int) -> Message | None:
        """The newest fresh message for ``receiver`` delivered by ``tick``; None if nothing new."""
        raise NotImplementedError

    def _fresh(self, receiver: int, sender: int, seq: int, modulo: int | None = None) -> bool:
        """Accept ``seq`` only when newer than the last one accepted from ``sender`` (sequence
        numbers wrap at ``modulo``: newer = ahead by less than half the range)."""
        last = self._last.get((receiver, sender))
        newer = last is None or (
            seq > last if modulo is None else 0 < (seq - last) % modulo < modulo // 2
        )
        if not newer:
            self.stats[receiver].reject(STALE)
            return False
        self._last[receiver, sender] = seq
        return True

    def _accepted(self, receiver: int, msg: Message, tick: int) -> Message:
        stats = self.stats[receiver]
        stats.received += 1
        if msg.tick >= 0:  # classic CAN carries no tick
            stats.age(tick - msg.tick)
        return msg

    def reset(self) -> None:
        """Drop everything in flight and forget the last accepted sequence numbers (a new
        episode); the statistics are kept, sequence numbers keep counting."""
        self._last = {}

    def close(self) -> None:
        pass

    def report(self) -> dict:
        return {str(k): v.as_dict() for k, v in self.stats.items()}


#: Who receives what each sender sends.
PEER = {LEADER: FOLLOWER, FOLLOWER: LEADER, POLICY: FOLLOWER}


class LocalLink(Link):
    """In-process link: a message is available to its peer in the same tick."""

    def __init__(self) -> None:
        super().__init__()
        self._box: dict[int, Message | None] = {LEADER: None, FOLLOWER: None}

    def transmit(self, msg: Message) -> None:
        receiver = PEER[msg.sender]
        self.stats[receiver].sent += 1
        box = self._box[receiver]
        if box is not None and box.sender == msg.sender and box.seq > msg.seq:
            self.stats[receiver].reject(STALE)  # overtaken in flight: the newer one stays
        else:
            self._box[receiver] = msg  # an unread older message is superseded

    def receive(self, receiver, tick):
        msg, self._box[receiver] = self._box[receiver], None
        if msg is None or not self._fresh(receiver, msg.sender, msg.seq):
            return None
        return self._accepted(receiver, msg, tick)

    def reset(self) -> None:
        super().reset()
        self._box = {LEADER: None, FOLLOWER: None}


class CanLink(Link):
    """Two python-can bus handles on one channel: the leader's and the follower's end."""

    def __init__(
        self, interface: str = "virtual", channel: str = "bilateral", fd: bool = True, **bus_kwargs
    ) -> None:
        import can

        super().__init__()
        self._can = can
        self.codec = FrameCodec(fd)
        self.fd = fd
        kwargs = {"interface": interface, "channel": channel, **bus_kwargs}
        if interface != "virtual":
            kwargs.setdefault("fd", fd)
        self._bus = {LEADER: can.Bus(**kwargs), FOLLOWER: can.Bus(**kwargs)}
        self._sender_bus = {LEADER: LEADER, FOLLOWER: FOLLOWER, POLICY: LEADER}
        #: Classic CAN reassembly, keyed by (receiver, sender): parts of two senders never mix.
        self._parts: dict[tuple[int, int], dict] = {}

    def transmit(self, msg: Message) -> None:
        bus = self._bus[self._sender_bus[msg.sender]]
        for arbitration_id, data in self.codec.encode(msg):
            bus.send(
                self._can.Message(
                    arbitration_id=arbitration_id,
                    data=data,
                    is_fd=self.fd,
                    bitrate_switch=self.fd,
                    is_extended_id=False,
                )
            )
        self.stats[PEER[msg.sender]].sent += 1

    def send_raw(self, from_side: int, arbitration_id: int, data: bytes, fd: bool) -> None:
        """Put any frame on the bus (tests: fuzzing)."""
        self._bus[from_side].send(
            self._can.Message(
                arbitration_id=arbitration_id, data=data, is_fd=fd, is_extended_id=False
            )
        )

    def receive(self, receiver, tick):
        stats, newest = self.stats[receiver], None
        bus = self._bus[receiver]
        while (frame := bus.recv(0.0)) is not None:
            accepted = self._accept(receiver, frame, stats)
            if accepted is not None:
                newest = accepted
        return None if newest is None else self._accepted(receiver, newest, tick)

    def _accept(self, receiver: int, frame, stats: LinkStats) -> Message | None:
        data = bytes(frame.data)
        if self.fd:
            decoded = self.codec.decode_fd(frame.arbitration_id, data, stats)
            if decoded is None:
                return None
            sender, seq, tick, values, flags = decoded
            modulo = 1 << 16
        else:
            decoded = self.codec.decode_classic(frame.arbitration_id, data, stats)
            if decoded is None:
                return None
            sender, seq, part, q = decoded
            pending = self._parts.setdefault((receiver, sender), {})
            if pending.get("seq") != seq:
                pending.clear()
                pending["seq"] = seq
            pending[part] = q
            if len([k for k in pending if k != "seq"]) < _CLASSIC_PARTS:
                return None
            values = np.concatenate([pending[k] for k in range(_CLASSIC_PARTS)]) * SCALE
            pending.clear()
            tick, modulo, flags = -1, 1 << 5, 0  # no room for a tick or flags in 8 x 8 bytes
        if PEER.get(sender) != receiver:
            stats.reject("wrong direction")
            return None
        if not self._fresh(receiver, sender, seq, modulo):
            return None
        return Message(sender, seq, tick, values, flags)

    def reset(self) -> None:
        super().reset()
        self._parts.clear()
        for bus in self._bus.values():  # frames of the last episode still on the bus
            while bus.recv(0.0) is not None:
                pass

    def close(self) -> None:
        for bus in self._bus.values():
            bus.shutdown()


@dataclass
class Faults:
    """Seeded fault injection on a link (ms and s; loss as a fraction 0..1)."""

    delay_ms: float = 0.0
    jitter_ms: float = 0.0
    loss: float = 0.0
    outages: tuple[tuple[float, float], ...] = ()  # (start s, duration s)
    seed: int = 0

    def validate(self) -> None:
        if self.delay_ms < 0 or self.jitter_ms < 0:
            raise ValueError("delay and jitter must be >= 0 ms")
        if not 0.0 <= self.loss < 1.0:
            raise ValueError(f"loss must be a fraction in [0, 1), got {self.loss}")
        for start, duration in self.outages:
            if start < 0 or duration <= 0:
                raise ValueError(f"outage ({start}, {duration}): start >= 0 s, duration > 0 s")


class FaultyLink(Link):
    """Delays, jitters, drops and blacks out the messages of an inner link (2 ms ticks).

    Messages are stamped by the inner link before they are delayed, so jitter really reorders
    them and the receiver's freshness check sees it. Outage times are relative to the start of
    the episode (the session's tick restarts at every reset), so an outage recurs in every
    episode of a run; :meth:`reset` drops the messages still delayed."""

    def __init__(self, inner: Link, faults: Faults, tick_s: float = 0.002) -> None:
        faults.validate()
        self.inner, self.faults, self.tick_s = inner, faults, tick_s
        self._rng = np.random.default_rng(faults.seed)
        self._queue: deque = deque()
        self.stats = inner.stats

    def _in_outage(self, tick: int) -> bool:
        t = tick * self.tick_s
        return any(start <= t < start + duration for start, duration in self.faults.outages)

    def send(self, sender, tick, values, flags: int = 0) -> None:
        msg = self.inner.stamp(sender, tick, values, flags)
        f = self.faults
        if self._in_outage(tick):
            self.stats[PEER[sender]].outage_dropped += 1
            return
        if f.loss and self._rng.random() < f.loss:
            self.stats[PEER[sender]].dropped += 1
            return
        delay = f.delay_ms + (self._rng.uniform(-f.jitter_ms, f.jitter_ms) if f.jitter_ms else 0)
        due = tick + max(0, int(round(delay * 1e-3 / self.tick_s)))
        self._queue.append((due, msg))
        self._release(tick)

    def stamp(self, sender, tick, values, flags: int = 0) -> Message:
        return self.inner.stamp(sender, tick, values, flags)

    def _release(self, tick: int) -> None:
        ready = [m for m in self._queue if m[0] <= tick]
        for m in ready:
            self._queue.remove(m)
        for _, msg in sorted(ready, key=lambda m: m[0]):  # in arrival order, not send order
            self.inner.transmit(msg)

    def receive(self, receiver, tick):
        self._release(tick)
        return self.inner.receive(receiver, tick)

    def reset(self) -> None:
        self._queue.clear()
        self.inner.reset()

    def close(self) -> None:
        self.inner.close()


def make_link(
    kind: str = "local",
    interface: str = "virtual",
    channel: str | None = None,
    fd: bool = True,
    faults: Faults | None = None,
) -> Link:
    """``local`` or ``can``, optionally wrapped with fault injection."""
    if kind == "local":
        link: Link = LocalLink()
    elif kind == "can":
        import uuid

        link = CanLink(interface, channel or f"bilateral-{uuid.uuid4().hex[:8]}", fd)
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
    from bilateral.session import Watchdog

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
            max(1, int(round(args.watchdog_ms / 2.0))),
            args.rearm_after,
            max(1, int(round(args.max_age_ms / 2.0))),
        )
    except ValueError as exc:
        parser.error(str(exc))
    injected = bool(faults.delay_ms or faults.jitter_ms or faults.loss or faults.outages)
    if args.link == "local" and not injected:
        return None, 1, watchdog
    try:
        link = make_link(args.link, args.can_interface, args.can_channel, not args.classic, faults)
    except Exception as exc:  # python-can raises interface-specific errors
        parser.exit(
            2,
            f"{parser.prog}: error: cannot open the CAN bus "
            f"({args.can_interface}, {args.can_channel}): {exc}\n",
        )
    return link, 2 if args.classic else 1, watchdog


def frame_time_us(payload_bytes: int, fd: bool, nominal_bps: float, data_bps: float) -> float:
    """Worst-case on-wire time of one 11-bit-ID frame [us], bit stuffing included.

    Classic CAN: 47 overhead bits + 8 n data bits, worst-case stuffing of the 34 + 8 n stuffed
    bits (one stuff bit per 4). CAN-FD with bit-rate switch: arbitration, control head and
    trailer (ACK, EOF, IFS) at the nominal rate; the data field, stuff count and CRC (17 bits up
    to 16 bytes, 21 above) with their fixed stuff bits at the data rate.
    """
    if not fd:
        bits = 47 + 8 * payload_bytes + (34 + 8 * payload_bytes - 1) // 4
        return bits / nominal_bps * 1e6
    crc = 17 if payload_bytes <= 16 else 21
    nominal_bits = 1 + 11 + 1 + 1 + 1 + 1 + 1  # SOF, ID, RRS, IDE, FDF, res, BRS
    nominal_bits += (nominal_bits - 1) // 4 + 1 + 2 + 7 + 3  # stuffing, CRC delim, ACK, EOF, IFS
    data_bits = 1 + 4 + 8 * payload_bytes  # ESI, DLC, data
    data_bits += data_bits // 4  # dynamic stuffing (worst case)
    data_bits += 4 + crc + (4 + crc) // 4 + 1  # stuff count, CRC, fixed stuff bits
    return nominal_bits / nominal_bps * 1e6 + data_bits / data_bps * 1e6


def bus_load(
    fd: bool = True,
    rate_hz: float = 500.0,
    nominal_bps: float = 1e6,
    data_bps: float = 5e6,
    directions: int = 2,
) -> dict:
    """Bus load of this module's frame layout: both arms' messages at ``rate_hz``."""
    frames, payload = (1, _FD_SIZE) if fd else (_CLASSIC_PARTS, 8)
    per_message = frames * frame_time_us(payload, fd, nominal_bps, data_bps)
    load = per_message * directions * rate_hz * 1e-6
    return {
        "layout": "CAN-FD 64 B" if fd else f"classic CAN {frames} x 8 B",
        "rate_hz": rate_hz,
        "frames_per_message": frames,
        "frame_time_us": per_message / frames,
        "message_time_us": per_message,
        "bus_load": load,
        "fits": load <= 0.7,
    }
