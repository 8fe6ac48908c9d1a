"""monitorH's face to the scheduler: the human's remaining time on the task in hand.

The Dynamic Scheduler asks a HumanMonitor for t_res; what stands behind it (OE-DTW on the wrist
stream, the simulated human's true progress, or nothing) is the runtime's choice.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

from cellctl.core.monitoring.remaining import OperatorPace, remaining, remaining_elapsed


class HumanMonitor(Protocol):
    def remaining(self, task: str, nominal: float, elapsed: float) -> float:
        """Estimated seconds left on `task`, begun `elapsed` seconds ago (nominal time given)."""
        ...

    def task_done(self, task: str, nominal: float, duration: float) -> None:
        """The human finished `task` in `duration` s: what the paced estimate learns from."""
        ...


class ElapsedMonitor:
    """The fallback with no stream or no template: t_H - elapsed, floored at 0."""

    def remaining(self, task: str, nominal: float, elapsed: float) -> float:
        return remaining_elapsed(elapsed, nominal)

    def task_done(self, task: str, nominal: float, duration: float) -> None:
        """Elapsed time has no progress to scale: nothing to learn."""


class ProgressMonitor:
    """Remaining time from a progress source (OE-DTW, or the simulated human's progress).

    `progress(task)` returns the current progress in (0, 1], or None when there is none (no
    stream, no template): then the elapsed-time fallback answers.
    """

    def __init__(self, progress: Callable[[str], float | None], method: str = "rate") -> None:
        self._progress = progress
        self.method = method
        self.pace = OperatorPace()

    def remaining(self, task: str, nominal: float, elapsed: float) -> float:
        return remaining(self.method, progress=self._progress(task), elapsed=elapsed,
                         nominal=nominal, pace=self.pace.value)

    def task_done(self, task: str, nominal: float, duration: float) -> None:
        self.pace.done(nominal, duration)
