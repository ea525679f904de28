"""The leader-follower link: each side's response (theta, omega, tau^res) crosses it every tick.

Implementations share one interface (:class:`Link`): ``send(side, tick, values, flags)`` from
one side, ``receive(side, tick)`` -> the newest fresh message for that side (or None).

- :class:`LocalLink`: in process, delivered in the same tick, no copies beyond the message.
- :class:`CanLink`: python-can, any interface (``virtual`` in tests, ``socketcan`` on a bus),
  frames as :mod:`bilateral.codec` lays them out; CAN-FD by default, classic CAN at a rate it
  can carry.
- fault injection wraps any link (:mod:`bilateral.faults`); :mod:`bilateral.link_cli` builds a
  link from the command-line options.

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

from pathlib import Path

import numpy as np

from bilateral.codec import (
    CLASSIC_PARTS,
    FOLLOWER,
    LEADER,
    POLICY,
    SCALE,
    STALE,
    FrameCodec,
    LinkStats,
    Message,
    NonFiniteMessage,
)
from robot_model.timing import CONTROL_PERIOD_S

__all__ = ["FOLLOWER", "LEADER", "PEER", "POLICY", "STALE", "CanLink", "Link", "LocalLink"]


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
        self,
        interface: str = "virtual",
        channel: str = "bilateral",
        fd: bool = True,
        log: str | Path | None = None,
        **bus_kwargs,
    ) -> None:
        """``log``: record every frame put on the bus with python-can's logger for the file's
        suffix (``.asc``, ``.blf``, ...), stamped with its simulated send time (tick x 2 ms);
        ``tools/canlog.py`` reads it back."""
        import can

        super().__init__()
        self._logger = can.Logger(str(log)) if log is not None else None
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
            frame = self._can.Message(
                timestamp=max(msg.tick, 0) * CONTROL_PERIOD_S,
                arbitration_id=arbitration_id,
                data=data,
                is_fd=self.fd,
                bitrate_switch=self.fd,
                is_extended_id=False,
            )
            bus.send(frame)
            if self._logger is not None:
                self._logger.on_message_received(frame)
        self.stats[PEER[msg.sender]].sent += 1

    def send_raw(self, from_side: int, arbitration_id: int, data: bytes, fd: bool) -> None:
        """Put any frame on the bus (tests: fuzzing); logged like the link's own."""
        frame = self._can.Message(
            arbitration_id=arbitration_id, data=data, is_fd=fd, is_extended_id=False
        )
        self._bus[from_side].send(frame)
        if self._logger is not None:
            self._logger.on_message_received(frame)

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
            if len([k for k in pending if k != "seq"]) < CLASSIC_PARTS:
                return None
            values = np.concatenate([pending[k] for k in range(CLASSIC_PARTS)]) * SCALE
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
        if self._logger is not None:
            self._logger.stop()
            self._logger = None
        for bus in self._bus.values():
            bus.shutdown()
