"""The leader-follower link: each side's response (theta, omega, tau^res) crosses it every tick.

Implementations share one interface (:class:`Link`): ``send(side, tick, values, flags)`` from
one side, ``receive(side, tick)`` -> the newest accepted message for that side (or None).

- :class:`LocalLink`: in process, delivered in the same tick, no copies beyond the message.
- :class:`CanLink`: python-can, any interface (``virtual`` in tests, ``socketcan`` on a bus),
  frames as :mod:`bilateral.codec` lays them out; CAN-FD by default, classic CAN at a rate it
  can carry.
- fault injection wraps any link (:mod:`bilateral.faults`); :mod:`bilateral.link_cli` builds a
  link from the command-line options.

Every receiver applies one acceptance rule (:mod:`bilateral.acceptance`: session, allowed
sender, sender epoch and send tick, not from the future) to the messages of every transport,
counting each refusal by reason, and reports how old the accepted ones were (``age_ticks``, on
the receiver's clock). Messages are stamped (session, epoch, tick, echo and hold) when the
sender hands them to the link (:meth:`Link.send`), before any fault injection, so a message
that a delay or jitter overtakes keeps its older stamp. Non-finite values are refused at the
sender (:class:`NonFiniteMessage`) instead of being quantised. :meth:`Link.reset` (called by the
session's reset) drops everything in flight and bumps every sender's epoch, so no frame of one
episode is accepted in the next. A python-can send or receive error, or a bus in its error
state, raises :class:`BusError` (the session puts both sides into the safe state).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

import numpy as np

from bilateral.acceptance import TELEOPERATION, Acceptance
from bilateral.codec import (
    CLASSIC_PARTS,
    FOLLOWER,
    LEADER,
    MAX_HOLD,
    NO_ECHO,
    POLICY,
    STALE,
    FrameCodec,
    LinkStats,
    Message,
    NonFiniteMessage,
)
from robot_model.timing import CONTROL_PERIOD_S

__all__ = [
    "FOLLOWER",
    "LEADER",
    "PEER",
    "POLICY",
    "STALE",
    "BusError",
    "CanLink",
    "Link",
    "LocalLink",
    "NonFiniteMessage",
]


class BusError(RuntimeError):
    """The bus failed: a send or receive error of the driver, or a bus in its error state."""


class Link:
    """Interface. ``receiver`` is the receiving side (LEADER or FOLLOWER).

    Subclasses implement :meth:`transmit` (put a stamped message on the medium) and
    :meth:`receive`; stamping, the acceptance rule and the statistics are shared.
    ``allowed``: who may command each receiving side (:data:`bilateral.acceptance.TELEOPERATION`
    or ``AUTONOMOUS``); ``session``: the rig's bus session (0-255); ``shared_clock``: both ends
    run on one tick counter (one process); ``epoch``: the senders' first epoch (None: drawn
    at random, so that a restarted process is a new epoch to its peer, adopted at once)."""

    stats: dict[int, LinkStats]

    def __init__(
        self,
        session: int = 0,
        allowed: dict | None = None,
        shared_clock: bool = True,
        epoch: int | None = None,
    ) -> None:
        if epoch is None:
            epoch = os.urandom(1)[0]
        if not 0 <= session <= 255:
            raise ValueError(f"session {session}: expected 0..255")
        self.session = session
        self.allowed = allowed or TELEOPERATION
        self._seq = {LEADER: 0, FOLLOWER: 0, POLICY: 0}
        self._epoch = {LEADER: epoch % 256, FOLLOWER: epoch % 256, POLICY: epoch % 256}
        #: side -> (the peer's tick it accepted last, its own tick then): the echo it sends.
        self._heard: dict[int, tuple[int, int]] = {}
        self.acceptance = {
            side: Acceptance(self.allowed[side], session, shared_clock)
            for side in (LEADER, FOLLOWER)
        }
        self.stats = {LEADER: LinkStats(), FOLLOWER: LinkStats()}

    def stamp(self, sender: int, tick: int, values: np.ndarray, flags: int = 0) -> Message:
        """The message as the sender hands it over: session, epoch, send tick, echo and hold.

        Raises :class:`NonFiniteMessage` for NaN/Inf values (nothing is sent)."""
        values = np.array(values, dtype=float)
        if not np.isfinite(values).all():
            raise NonFiniteMessage(
                f"message of sender {sender} at tick {tick} has non-finite values at "
                f"{np.flatnonzero(~np.isfinite(values)).tolist()}; not sent"
            )
        self._seq[sender] += 1
        heard = self._heard.get(sender)
        echo, hold = (heard[0], min(tick - heard[1], MAX_HOLD)) if heard else (NO_ECHO, MAX_HOLD)
        return Message(
            sender, self._seq[sender], tick, values, flags,
            self.session, self._epoch[sender], echo, hold,
        )  # fmt: skip

    def send(self, sender: int, tick: int, values: np.ndarray, flags: int = 0) -> None:
        self.transmit(self.stamp(sender, tick, values, flags))

    def transmit(self, msg: Message) -> None:
        raise NotImplementedError

    def receive(self, receiver: int, tick: int) -> Message | None:
        """The newest accepted message for ``receiver`` delivered by ``tick``; None if none."""
        raise NotImplementedError

    def _accept(self, receiver: int, msg: Message, tick: int) -> bool:
        """The acceptance rule; an accepted message becomes ``receiver``'s echo."""
        stats = self.stats[receiver]
        acceptance = self.acceptance[receiver]
        if not acceptance.accept(msg, tick, stats):
            return False
        self._heard[receiver] = (msg.tick, tick)
        stats.received += 1
        at = acceptance.sent_at(msg)
        if at is not None:
            stats.age(int(round(tick - at)))
        return True

    def sent_at(self, receiver: int, msg: Message) -> float | None:
        """An accepted message's send tick on ``receiver``'s clock (None: not yet known)."""
        return self.acceptance[receiver].sent_at(msg)

    def reset(self) -> None:
        """A new episode: drop everything in flight and bump every sender's epoch, so that a
        straggler of the last episode is refused; the statistics are kept."""
        for sender in self._epoch:
            self._epoch[sender] = (self._epoch[sender] + 1) % 256
        self._heard = {}
        for rule in self.acceptance.values():
            rule.forget_live()

    def close(self) -> None:
        pass

    def report(self) -> dict:
        return {str(k): v.as_dict() for k, v in self.stats.items()}


#: Who receives what each sender sends.
PEER = {LEADER: FOLLOWER, FOLLOWER: LEADER, POLICY: FOLLOWER}
#: Refusal reason: a classic message abandoned with parts missing when a part of another
#: message of its sender arrived (a part lost or corrupted on the bus).
INCOMPLETE = "incomplete message"
#: The most ticks between the first and the last received part of one classic message.
PART_SPREAD_TICKS = 8


class LocalLink(Link):
    """In-process link: a message is available to its peer in the same tick."""

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self._inbox: dict[int, list[Message]] = {LEADER: [], FOLLOWER: []}

    def transmit(self, msg: Message) -> None:
        receiver = PEER[msg.sender]
        self.stats[receiver].sent += 1
        self._inbox[receiver].append(msg)

    def receive(self, receiver, tick):
        newest = None
        for msg in self._inbox[receiver]:  # in arrival order, as on a bus
            if self._accept(receiver, msg, tick):
                newest = msg
        self._inbox[receiver].clear()
        return newest

    def reset(self) -> None:
        super().reset()
        self._inbox = {LEADER: [], FOLLOWER: []}


class CanLink(Link):
    """Two python-can bus handles on one channel: the leader's and the follower's end."""

    def __init__(
        self,
        interface: str = "virtual",
        channel: str = "bilateral",
        fd: bool = True,
        log: str | Path | None = None,
        session: int = 0,
        allowed: dict | None = None,
        shared_clock: bool = True,
        epoch: int | None = None,
        **bus_kwargs,
    ) -> None:
        """``log``: record every frame put on the bus with python-can's logger for the file's
        suffix (``.asc``, ``.blf``, ...), stamped with its simulated send time (tick x 2 ms);
        ``tools/canlog.py`` reads it back."""
        import can

        super().__init__(session, allowed, shared_clock, epoch)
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
        #: Fault injection (bilateral.faults): ``lose_frame()`` true drops the frame being sent.
        self.lose_frame: Callable[[], bool] | None = None

    def _bus_error(self, side: int, what: str, exc: Exception) -> BusError:
        self.stats[side].bus_errors += 1
        return BusError(f"CAN {what} failed on the {('leader', 'follower')[side]}'s bus: {exc}")

    def transmit(self, msg: Message) -> None:
        side = self._sender_bus[msg.sender]
        bus = self._bus[side]
        for arbitration_id, data in self.codec.encode(msg):
            if self.lose_frame is not None and self.lose_frame():
                self.stats[PEER[msg.sender]].frames_lost += 1
                continue
            frame = self._can.Message(
                timestamp=max(msg.tick, 0) * CONTROL_PERIOD_S,
                arbitration_id=arbitration_id,
                data=data,
                is_fd=self.fd,
                bitrate_switch=self.fd,
                is_extended_id=False,
            )
            try:
                bus.send(frame)
            except self._can.CanError as exc:
                raise self._bus_error(side, "send", exc) from None
            if self._logger is not None:
                self._logger.on_message_received(frame)
        self.stats[PEER[msg.sender]].sent += 1

    def send_raw(self, from_side: int, frame_or_id, data: bytes = b"", fd: bool = True) -> None:
        """Put any frame on the bus (tests: fuzzing, error frames); logged like the link's own.
        ``frame_or_id``: a ``can.Message`` or an arbitration ID."""
        frame = frame_or_id
        if not isinstance(frame, self._can.Message):
            frame = self._can.Message(
                arbitration_id=frame_or_id, data=data, is_fd=fd, is_extended_id=False
            )
        self._bus[from_side].send(frame)
        if self._logger is not None:
            self._logger.on_message_received(frame)

    def receive(self, receiver, tick):
        stats, newest = self.stats[receiver], None
        bus = self._bus[receiver]
        try:
            if bus.state == self._can.BusState.ERROR:
                raise self._can.CanOperationError("the bus is in its error state")
            while (frame := bus.recv(0.0)) is not None:
                msg = self._decode(receiver, frame, stats, tick)
                if msg is not None and self._accept(receiver, msg, tick):
                    newest = msg
        except self._can.CanError as exc:
            raise self._bus_error(receiver, "receive", exc) from None
        return newest

    def _decode(self, receiver: int, frame, stats: LinkStats, tick: int) -> Message | None:
        if frame.is_error_frame or frame.is_remote_frame:
            stats.reject("error or remote frame")
            return None
        data = bytes(frame.data)
        if self.fd:
            return self.codec.decode_fd(frame.arbitration_id, data, stats)
        decoded = self.codec.decode_part(frame.arbitration_id, data, stats)
        if decoded is None:
            return None
        sender, seq, part, signals, raw = decoded
        pending = self._parts.setdefault((receiver, sender), {})
        # A message's 10 frames leave in one tick: parts older than PART_SPREAD_TICKS belong
        # to a message whose rest was lost (the 4-bit number repeats every 16 messages).
        stale = tick - pending.get("at", tick) > PART_SPREAD_TICKS
        if pending.get("seq") != seq or stale:
            if len(pending) > 2:
                stats.reject(INCOMPLETE)
            pending.clear()
            pending["seq"], pending["at"] = seq, tick
        pending[part] = (signals, raw)
        if len(pending) - 2 < CLASSIC_PARTS:
            return None
        del pending["seq"], pending["at"]
        parts = dict(pending)
        pending.clear()
        return self.codec.assemble(sender, parts, stats)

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
