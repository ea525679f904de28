"""Seeded fault injection on any link: fixed delay, jitter, message loss and outages, and on a
CAN link the loss of single frames (one part of a classic message)."""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from bilateral.codec import Message
from bilateral.link import PEER, Link
from robot_model.timing import CONTROL_PERIOD_S


@dataclass
class Faults:
    """Seeded fault injection on a link (ms and s; losses as fractions 0..1).

    ``loss`` drops whole messages before they reach the bus; ``frame_loss`` drops single CAN
    frames on it (a CAN link only): on CAN-FD a message is one frame, on classic CAN one of
    its ten parts, so the receiver is left with an incomplete message."""

    delay_ms: float = 0.0
    jitter_ms: float = 0.0
    loss: float = 0.0
    outages: tuple[tuple[float, float], ...] = ()  # (start s, duration s)
    seed: int = 0
    frame_loss: float = 0.0

    def injects(self) -> bool:
        """Whether any fault is configured (none: the link is used bare)."""
        return bool(self.delay_ms or self.jitter_ms or self.loss or self.outages or self.frame_loss)

    def validate(self) -> None:
        numbers = (
            self.delay_ms,
            self.jitter_ms,
            self.loss,
            self.frame_loss,
            *(x for o in self.outages for x in o),
        )
        if not all(math.isfinite(x) for x in numbers):
            raise ValueError(f"fault parameters must be finite, got {self}")
        if self.delay_ms < 0 or self.jitter_ms < 0:
            raise ValueError("delay and jitter must be >= 0 ms")
        if not 0.0 <= self.loss < 1.0:
            raise ValueError(f"loss must be a fraction in [0, 1), got {self.loss}")
        if not 0.0 <= self.frame_loss < 1.0:
            raise ValueError(f"frame loss must be a fraction in [0, 1), got {self.frame_loss}")
        for start, duration in self.outages:
            if start < 0 or duration <= 0:
                raise ValueError(f"outage ({start}, {duration}): start >= 0 s, duration > 0 s")


class FaultyLink(Link):
    """Delays, jitters, drops and blacks out the messages of an inner link (2 ms ticks).

    Messages are stamped by the inner link before they are delayed, so jitter really reorders
    them and the receiver's freshness check sees it. Outage times are relative to the start of
    the episode (the session's tick restarts at every reset), so an outage recurs in every
    episode of a run; :meth:`reset` drops the messages still delayed. Frame loss draws from
    its own seeded stream, so adding it leaves the message faults of a seed as they were."""

    def __init__(self, inner: Link, faults: Faults, tick_s: float = CONTROL_PERIOD_S) -> None:
        faults.validate()
        self.inner, self.faults, self.tick_s = inner, faults, tick_s
        self._rng = np.random.default_rng(faults.seed)
        if faults.frame_loss:
            if not hasattr(inner, "lose_frame"):
                raise ValueError(
                    f"frame loss acts on CAN frames; {type(inner).__name__} has none "
                    "(use a CAN link)"
                )
            frame_rng = np.random.default_rng([faults.seed, 1])
            inner.lose_frame = lambda: frame_rng.random() < faults.frame_loss
        self._queue: deque = deque()
        self.stats = inner.stats
        self.acceptance = inner.acceptance
        self.session, self.allowed = inner.session, inner.allowed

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
