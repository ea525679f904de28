"""The 2 ms period on absolute deadlines: each tick's deadline is the start plus k periods, so
a late tick does not shift the ones after it (a relative ``sleep(0.002)`` drifts by the work
of every tick)."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

from robot_model.timing import CONTROL_PERIOD_S

#: The last stretch before a deadline is spun, not slept: the OS wakes a sleeper late.
SPIN_S = 2e-4


@dataclass
class DeadlineClock:
    """``wait()`` returns at the next deadline. A tick that starts after its deadline is an
    overrun; when more than one whole period is lost, the missed deadlines are skipped
    (counted in ``missed``) instead of run back to back."""

    period_s: float = CONTROL_PERIOD_S
    overruns: int = 0
    missed: int = 0
    #: Deadlines the last ``wait()`` skipped (0: it was on time or merely late).
    lost_last: int = 0
    periods: list[float] = field(default_factory=list)
    record: bool = False

    def __post_init__(self) -> None:
        if not self.period_s > 0:
            raise ValueError("the clock's period must be > 0 s")
        self._next: float | None = None
        self._last: float | None = None

    def start(self) -> None:
        self._next = time.perf_counter() + self.period_s
        self._last = None

    def wait(self) -> float:
        """Block until the next deadline; the time [s] (perf_counter) it returned at."""
        if self._next is None:
            self.start()
        now = time.perf_counter()
        self.lost_last = 0
        if now > self._next:
            self.overruns += 1
            lost = int((now - self._next) // self.period_s)
            self.lost_last = lost
            if lost:
                self.missed += lost
                self._next += lost * self.period_s
        else:
            if self._next - now > SPIN_S:
                time.sleep(self._next - now - SPIN_S)
            while time.perf_counter() < self._next:
                pass
            now = time.perf_counter()
        if self.record and self._last is not None:
            self.periods.append(now - self._last)
        self._last = now
        self._next += self.period_s
        return now
