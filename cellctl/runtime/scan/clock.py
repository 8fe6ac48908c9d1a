"""The injectable cell clock: one protocol, virtual, real and accelerated implementations.

The scan runner only ever asks `now()` and `sleep_until(t)` in cell seconds. Virtual time jumps
(a discrete-event clock: nothing sleeps, a shift simulates in milliseconds); real time sleeps to
absolute deadlines with a short final spin (asyncio/`time.sleep` wake 1-2 ms late); accelerated
time is real time scaled by a speed factor, for simulated cells only.
"""

from __future__ import annotations

import threading
import time
from typing import Protocol, runtime_checkable

_SPIN_S = 0.0015  # real seconds spun before a deadline instead of slept


class Clock(Protocol):
    virtual: bool

    def now(self) -> float:
        """Cell seconds since the clock started."""
        ...

    def sleep_until(self, t: float) -> None:
        """Return at cell time t (at once if t has passed)."""
        ...


@runtime_checkable
class WakeableClock(Clock, Protocol):
    """A clock whose sleep an input can cut short (real and accelerated time): a panel press
    is scanned when it arrives, not up to a period later (DESIGN §9, button → command)."""

    def sleep_until_woken(self, t: float, wake: threading.Event) -> bool:
        """As `sleep_until`, but return early once `wake` is set (clearing it): True then."""
        ...


class VirtualClock:
    """Discrete-event time: `sleep_until` moves the clock, it never waits."""

    virtual = True

    def __init__(self, start: float = 0.0) -> None:
        self._t = start

    def now(self) -> float:
        return self._t

    def sleep_until(self, t: float) -> None:
        if t > self._t:
            self._t = t


class AcceleratedClock:
    """Real time scaled by `speed` (cell seconds per real second); speed 1 is real time."""

    virtual = False

    def __init__(self, speed: float = 1.0, start: float = 0.0) -> None:
        if not speed > 0:
            raise ValueError(f"speed must be > 0, got {speed}")
        self.speed = speed
        self._t0 = time.monotonic() - start / speed  # `start`: a resumed shift's cell time

    def now(self) -> float:
        return (time.monotonic() - self._t0) * self.speed

    def sleep_until(self, t: float) -> None:
        target = self._t0 + t / self.speed
        while True:
            left = target - time.monotonic()
            if left <= 0:
                return
            if left > _SPIN_S:
                time.sleep(left - _SPIN_S)

    def sleep_until_woken(self, t: float, wake: threading.Event) -> bool:
        target = self._t0 + t / self.speed
        while True:
            left = target - time.monotonic()
            if wake.is_set():
                wake.clear()
                return left > 0
            if left <= 0:
                return False
            if left > _SPIN_S:
                wake.wait(left - _SPIN_S)


class RealClock(AcceleratedClock):
    """Wall-clock time (monotonic), for the real cell."""

    def __init__(self) -> None:
        super().__init__(1.0)
