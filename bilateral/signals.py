"""SIGINT/SIGTERM handling for the command-line tools: finish the tick, put the arms into their
safe state (the session's emergency stop: damped hold with gravity, no force command), close
files properly, then exit (no half-written episode, no traceback). The loops that take the
flag call the emergency stop themselves (bilateral.collect.run_demonstration,
learning.autonomous.run_policy)."""

from __future__ import annotations

import signal
from contextlib import contextmanager


class StopFlag:
    """Callable flag set by SIGINT or SIGTERM; ``signal_name`` says which."""

    def __init__(self) -> None:
        self.signal_name: str | None = None

    def __call__(self) -> bool:
        return self.signal_name is not None

    def set(self, signum: int, _frame=None) -> None:
        self.signal_name = signal.Signals(signum).name


@contextmanager
def graceful_stop():
    """Within the block, SIGINT and SIGTERM set the yielded flag instead of killing."""
    flag = StopFlag()
    previous = {s: signal.signal(s, flag.set) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield flag
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
