"""Scan-clock timers: deadlines in cell time, checked by the scan loop, never threads.

A timer can be paused (the robot's task timeout does not run while a protective stop holds the
robot) and resumed with the time it had left. Expiry is seen by the scan that reads it, and fed
to the statecharts as an event.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class _Timer:
    deadline: float
    paused_left: float | None = None


class ScanTimers:
    def __init__(self) -> None:
        self._timers: dict[str, _Timer] = {}

    def arm(self, name: str, now: float, seconds: float) -> None:
        self._timers[name] = _Timer(deadline=now + seconds)

    def cancel(self, name: str) -> None:
        self._timers.pop(name, None)

    def armed(self, name: str) -> bool:
        return name in self._timers

    def pause(self, name: str, now: float) -> None:
        t = self._timers.get(name)
        if t is not None and t.paused_left is None:
            t.paused_left = max(0.0, t.deadline - now)

    def resume(self, name: str, now: float) -> None:
        t = self._timers.get(name)
        if t is not None and t.paused_left is not None:
            t.deadline, t.paused_left = now + t.paused_left, None

    def expired(self, name: str, now: float) -> bool:
        """True once (the timer is removed) when the deadline has passed and it is running."""
        t = self._timers.get(name)
        if t is None or t.paused_left is not None or now < t.deadline - 1e-9:
            return False
        del self._timers[name]
        return True

    def next_deadline(self) -> float | None:
        running = [t.deadline for t in self._timers.values() if t.paused_left is None]
        return min(running) if running else None
