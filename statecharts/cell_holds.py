"""Why the cell chart holds its job: a lost panel, the service's stop, the plant's Hold, a
journal that cannot be written.

A mixin of `CellChart` (one concept apart from the level loop). A lost panel and the plant's
Hold(reason) pause at the next level boundary; the stop starts nothing new; the job resumes
once no reason is left (the plant's only by its Release()). Jobs the plant queues
(EnqueueJobs) extend the shift the chart walks through.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from cellctl.core.scheduler.execution import Message
from statecharts.commands import Held, Released


class Holds:
    """The holds of the cell chart and the plant's queue (the chart's triggers and log)."""

    plant_hold: str | None
    panel_lost: str | None
    shift: list[str]
    holds: set[str]
    now: float
    _log: Any  # the chart's, as are `context`, `emit`, `pause`, `resume`, `is_job*`

    def panel(self, online: bool, reason: str | None = None) -> None:
        """The panel's heartbeat lost or back: pause at the next level boundary, resume."""
        if online:
            if self.panel_lost is not None:
                self._log.info("panel back", **self.context())
            self.panel_lost = None
            self._release("panel")
        elif self.panel_lost is None:
            self.panel_lost = reason or "panel lost"
            self._log.warning("panel lost: pausing at the level boundary",
                              reason=self.panel_lost, **self.context())

    def hold_for_stop(self) -> None:
        """The service stops: start nothing new (what is in hand finishes or is aborted)."""
        if self.is_job(allow_substates=True):
            self._hold("stop")

    def hold(self, why: str, reason: str | None = None) -> None:
        """Hold the job for `why` (e.g. "journal": it cannot be written): start nothing new,
        what is in hand runs to its end; `release(why)` lets it go on."""
        self._hold(why, reason)

    def release(self, why: str) -> None:
        self._release(why)

    def _hold(self, why: str, reason: str | None = None) -> None:
        """Pause for `why` (queued: a trigger fired in a callback runs after it; `pause`
        outside a level is ignored, and the next level's start holds again). A hold asked
        for again (the stop, every scan until the robot is safe) pauses only a running
        level, so a standing hold is not an ignored trigger a scan."""
        new = why not in self.holds
        if new:
            reason = {"panel": self.panel_lost, "opcua": self.plant_hold}.get(why, reason)
            self.emit(Held(why, self.now, reason))
        self.holds.add(why)
        if new or self.is_job_level():
            self.pause()

    def _release(self, why: str) -> None:
        """Resume once no reason to hold is left (queued after any pause fired before)."""
        if why in self.holds:
            self.holds.discard(why)
            self.emit(Released(why, self.now))
        if not self.holds:
            self.resume()

    def hold_plant(self, reason: str) -> None:
        """The plant's Hold(reason): like a lost panel, the job pauses at the next level
        boundary, and only the plant's Release() lets it go on (DESIGN §12)."""
        self.plant_hold = reason or "held by the plant"
        self._log.warning("plant hold: pausing at the level boundary", reason=self.plant_hold,
                          **self.context())

    def release_plant(self) -> None:
        self.plant_hold = None
        self._log.info("plant hold released", **self.context())
        self._release("opcua")

    def enqueue(self, jobs: list[str]) -> None:
        """Jobs appended to the running shift (the plant's EnqueueJobs)."""
        self.shift.extend(jobs)
        self._log.info("jobs queued", jobs=jobs, shift_length=len(self.shift), **self.context())

    def _hold_at_start(self) -> bool:
        """A job starts at a level boundary: it starts nothing yet while the panel is lost,
        the plant holds it or a stop or the journal's hold stands (the pause is queued: hold
        now); True when it is held."""
        why = self._boundary_hold()
        standing = sorted(self.holds & {"stop", "journal"})
        held = why is not None or bool(standing)
        if held:
            self._hold(why or standing[0])
        return held

    def _hold_at_level(self) -> None:
        """A level starts: the lost panel or the plant's Hold pause it (the plant's Hold
        stands on its own too, so the panel back does not end it)."""
        why = self._boundary_hold()
        if why is not None:
            self._hold(why)
        if why == "panel" and self.plant_hold is not None:
            self._hold("opcua")

    def _interrupts(self, messages: Sequence[Message]) -> None:
        """The human's `interrupted` holds the job; the chart's own `cleared` lets it go on."""
        if any(m.kind == "interrupted" for m in messages):
            self._hold("interrupted")
        if any(m.kind == "cleared" for m in messages):
            self._release("interrupted")

    def _boundary_hold(self) -> str | None:
        """What holds the job at a level boundary: the lost panel, the plant's Hold."""
        if self.panel_lost is not None:
            return "panel"
        return "opcua" if self.plant_hold is not None else None
