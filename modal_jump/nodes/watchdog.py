"""Stale-input detection on a clock the caller passes (the nodes: wall time)."""
from __future__ import annotations

import math

__all__ = ['StaleWatchdog']


class StaleWatchdog:
    """Stale-input detector; times [ns] on the caller's clock (the nodes pass wall time).

    ``feed(now_ns)`` at each accepted input; ``check(now_ns)`` returns ``'stale'`` on the
    transition to stale (no input for longer than ``timeout``), ``'resumed'`` on the first
    ``feed`` after being stale (via :meth:`feed`'s return value), else ``None``.  Before the
    first input the watchdog is not armed (a node that never got data is "waiting", not
    "stale").
    """

    def __init__(self, timeout: float):
        if not (math.isfinite(timeout) and timeout > 0.0):
            raise ValueError(f'timeout: must be finite and > 0 [s] (got {timeout})')
        self.timeout_ns = int(round(timeout * 1e9))
        self.last_ns: int | None = None
        self.stale = False
        self.trips = 0

    def feed(self, now_ns: int) -> str | None:
        self.last_ns = int(now_ns)
        if self.stale:
            self.stale = False
            return 'resumed'
        return None

    def check(self, now_ns: int) -> str | None:
        if self.last_ns is None or self.stale:
            return None
        if int(now_ns) - self.last_ns > self.timeout_ns:
            self.stale = True
            self.trips += 1
            return 'stale'
        return None
