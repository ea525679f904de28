"""The acceptance rule every receiver applies, the same in process, on CAN-FD and on classic CAN,
and the age of a command on the receiver's clock.

A message is accepted only if

1. it is of the receiver's bus **session** (``--session-id``): two rigs, or a left-over process
   of another run, on one bus do not cross-talk;
2. its **sender may command** this side: the leader commands the follower and the follower the
   leader in teleoperation; in autonomous mode only the policy commands the follower;
3. it is **newer** than the last one accepted from that sender: a new **epoch** of the sender
   (drawn at every start, bumped at every episode) is adopted at once and counted as a resync
   once the current epoch has been silent for ``live_ticks``; while it is live, a new epoch is
   a second sender (another rig, a left-over process, a replayed recording) and refused.
   Within an epoch the 32-bit send tick must be later. A message of a retired epoch (a
   straggler of an earlier episode), or of the current epoch but older than the last
   accepted, is refused, unless ``resync_after`` of them arrive in order with no live message
   between: then a restarted sender that drew a retired or the current epoch is adopted;
4. it is **not from the future**: stamped at most ``future_ticks`` after the receiver's tick
   (on the receiver's clock).

The **age** of a command is the receiver's tick minus its send tick on the receiver's clock.
Two processes of one host (``shared_clock``) share the session's tick; between two hosts the
clock offset is measured from the echoes every message carries (:mod:`bilateral.codec`): with
``t1`` the receiver's tick that the sender echoes, ``hold`` the sender's ticks from accepting
it to sending, ``t3`` the send tick and ``t4`` the receiving tick, the round trip is
``(t4 - t1) - hold`` and the offset of the sender's clock ``((t3 - hold - t1) + (t3 - t4)) / 2``;
the sample with the smallest round trip of the epoch is kept (its error is at most half the
round trip's asymmetry), unless a later sample cannot agree with it within their round trips:
then a tick counter jumped (a host stalled) and the measurement starts over. Until a first
sample arrives the age of a two-host command is unknown, and such a command is not applied.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

from bilateral.codec import FOLLOWER, LEADER, MAX_HOLD, NO_ECHO, POLICY, STALE, LinkStats, Message

#: Rejection reasons (``LinkStats.rejected``).
WRONG_SESSION = "wrong session"
NOT_ALLOWED = "sender not allowed"
OLD_EPOCH = "old epoch"
#: A new epoch of a sender whose current epoch is still live: a second rig or process on the
#: bus with the same session and sender id, or a replayed recording (not a restart).
CONFLICTING_EPOCH = "new epoch while the sender is live"
FROM_FUTURE = "from the future"

#: Who may command each receiving side.
TELEOPERATION = {LEADER: frozenset({FOLLOWER}), FOLLOWER: frozenset({LEADER})}
AUTONOMOUS = {LEADER: frozenset({FOLLOWER}), FOLLOWER: frozenset({POLICY})}


@dataclass
class _Sender:
    """What a receiver knows of one sender: its epoch, the last tick accepted in it, the epochs
    it retired, and the clock offset measured in this epoch."""

    epoch: int
    last_tick: int = -1
    retired: deque = field(default_factory=lambda: deque(maxlen=8))
    offset: float | None = None  # sender clock - receiver clock [ticks]
    best_round_trip: float = float("inf")
    candidate: tuple[int, int, int] | None = None  # (epoch, last tick, count) of a resync
    clock_jumps: int = 0  # samples that voided the kept offset (a tick counter jumped)
    restart: tuple[int, int] | None = None  # (last tick, count) of a same-epoch restart
    last_rx: float = float("-inf")  # the receiver's tick of the last message accepted


class Acceptance:
    """The acceptance rule of one receiving side (see the module docstring)."""

    def __init__(
        self,
        allowed: frozenset[int],
        session: int = 0,
        shared_clock: bool = True,
        future_ticks: int = 2,
        resync_after: int = 25,
        live_ticks: int = 5,
    ) -> None:
        self.allowed, self.session = allowed, session
        self.shared_clock, self.future_ticks = shared_clock, future_ticks
        self.resync_after = resync_after
        self.live_ticks = live_ticks
        self._senders: dict[int, _Sender] = {}

    def offset(self, sender: int) -> float | None:
        """The sender's clock minus this receiver's [ticks]; None while unknown."""
        if self.shared_clock:
            return 0.0
        state = self._senders.get(sender)
        return None if state is None else state.offset

    def sent_at(self, msg: Message) -> float | None:
        """The message's send tick on this receiver's clock (None while the offset is unknown)."""
        offset = self.offset(msg.sender)
        return None if offset is None else msg.tick - offset

    def accept(self, msg: Message, tick: int, stats: LinkStats) -> bool:
        """Whether ``msg``, arriving at ``tick``, is accepted; a refusal is counted by reason."""
        if msg.session != self.session:
            stats.reject(WRONG_SESSION)
            return False
        if msg.sender not in self.allowed:
            stats.reject(NOT_ALLOWED)
            return False
        state = self._senders.get(msg.sender)
        adopt = state is None or msg.epoch != state.epoch
        if adopt and state is not None and tick - state.last_rx < self.live_ticks:
            if msg.epoch not in state.retired:  # (a straggler of a retired one: below)
                stats.reject(CONFLICTING_EPOCH)
                return False
        if state is not None and msg.epoch in state.retired and not self._resync(state, msg):
            stats.reject(OLD_EPOCH)
            return False
        if not adopt and msg.tick <= state.last_tick:
            if not self._restarted(state, msg):
                stats.reject(STALE)
                return False
            stats.resyncs += 1  # the same epoch drawn again by a restarted sender
            state.last_tick = -1
        elif state is not None:
            state.restart = None
        if not adopt or self.shared_clock:
            at = msg.tick - (0.0 if self.shared_clock else state.offset or 0.0)
            if not self.shared_clock and state.offset is not None and at > tick + self.future_ticks:
                # Two hosts: this side's own tick counter may have jumped (it stalled); the
                # message's echo tells, and a new offset may place it in the present.
                self._measure(state, msg, tick)
                at = msg.tick - state.offset
            if (self.shared_clock or state.offset is not None) and at > tick + self.future_ticks:
                stats.reject(FROM_FUTURE)
                return False
        if adopt:
            if state is not None:
                stats.resyncs += 1
                state.retired.append(state.epoch)
            retired = state.retired if state is not None else deque(maxlen=8)
            if msg.epoch in retired:
                retired.remove(msg.epoch)
            state = self._senders[msg.sender] = _Sender(msg.epoch, retired=retired)
        state.last_tick = msg.tick
        state.last_rx = tick
        self._measure(state, msg, tick)
        return True

    def forget_live(self) -> None:
        """A new episode of this process's own link: the senders' epochs change on purpose,
        so the next one is adopted at once (not refused as a second sender)."""
        for state in self._senders.values():
            state.last_rx = float("-inf")

    def _restarted(self, state: _Sender, msg: Message) -> bool:
        """A message of the current epoch but older than the last accepted: a straggler, or a
        restarted sender that drew the same epoch. ``resync_after`` of them in order, with no
        message of the live sender between (it would be accepted and clear the count): the
        latter, adopted."""
        last, count = state.restart or (-1, 0)
        count = count + 1 if msg.tick > last else 1
        state.restart = (msg.tick, count)
        if count < self.resync_after:
            return False
        state.restart = None
        return True

    def _resync(self, state: _Sender, msg: Message) -> bool:
        """A message of a retired epoch: adopted only after ``resync_after`` of that epoch in
        order (a restarted sender, not a straggler)."""
        epoch, last, count = state.candidate or (-1, -1, 0)
        if epoch == msg.epoch and msg.tick > last:
            count += 1
        else:
            count = 1
        state.candidate = (msg.epoch, msg.tick, count)
        if count < self.resync_after:
            return False
        state.candidate = None
        return True

    def _measure(self, state: _Sender, msg: Message, tick: int) -> None:
        if self.shared_clock or msg.echo == NO_ECHO or msg.hold >= MAX_HOLD:
            return
        round_trip = (tick - msg.echo) - msg.hold
        if round_trip < 0 or msg.echo > tick:  # an echo from before this side's own restart
            return
        offset = ((msg.tick - msg.hold - msg.echo) + (msg.tick - tick)) / 2.0
        # Each sample bounds the offset within half its round trip. One that cannot agree with
        # the kept one means a tick counter jumped (a host stalled and skipped ticks): the kept
        # sample is void, and the measurement starts over from this one.
        if state.offset is not None:
            tolerance = (round_trip + state.best_round_trip) / 2.0 + 1.0
            if abs(offset - state.offset) > tolerance:
                state.best_round_trip = float("inf")
                state.clock_jumps += 1
        if round_trip <= state.best_round_trip:
            state.best_round_trip = round_trip
            state.offset = offset
