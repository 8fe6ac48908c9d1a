"""What the cell chart shows (DESIGN §8, §11): why each agent waits, and the panel's cell state.

A mixin of the cell chart (statecharts/cell.py), read by the scan's snapshot and the display:
it reads the chart's state and never changes it.
"""

from __future__ import annotations

from typing import Any

from cellctl.core.levels import level_number
from cellctl.core.model import Agent, Plan
from cellctl.core.scheduler.schedule import peek


class CellView:
    """The cell chart's face: `waiting()` and `display` (its states' names from the chart)."""

    holds: set[str]
    panel_lost: str | None
    plant_hold: str | None
    rest_reason: str
    fault_reason: str | None
    job: Any
    ex: Any
    ctx: Any

    def waiting(self) -> dict[str, str]:
        """Why each agent without a task in hand waits (the scan's snapshot says it)."""
        if self.is_job_planning():
            return {a.value: f"planning job {self.job}" for a in Agent}
        if self.is_job_paused():
            why = ", ".join(sorted(self.holds)) + (f" ({self.panel_lost})"
                                                   if self.panel_lost else "") + (
                f" (plant: {self.plant_hold})" if self.plant_hold else "")
            return {a.value: f"paused: {why}" for a in Agent}
        if self.is_job_rest():
            return {a.value: f"rest: {self.rest_reason}" for a in Agent}
        if self.is_fault():
            return {a.value: f"fault: {self.fault_reason}" for a in Agent}
        if self.ex is None or self.ctx is None or self.ex.done:
            return {}
        out = {}
        for a in Agent:
            if self.ex.in_hand(a) is not None:
                continue
            nxt = peek(self.ex.schedule, a, self.ex.level)
            if nxt is None:
                out[a.value] = f"nothing left in level {level_number(self.ex.level)}"
            else:
                missing = sorted(self.ctx.preds.get(nxt, frozenset()) - self.ex.finished)
                out[a.value] = (f"{nxt} waits for {', '.join(missing)}" if missing
                                else f"{nxt} next")
        return out

    @property
    def display(self) -> str:
        """What the panel's cell state shows: planning, running, paused, rest, fault, idle."""
        if self.is_job_planning():
            return "planning"
        if self.is_job_paused():
            return "paused"
        if self.is_job_rest():
            return "rest"
        if self.is_fault():
            return "fault"
        return "running" if self.is_job(allow_substates=True) else "idle"

    def _not_now(self) -> str:
        """Why no message is taken now (outside a job's level loop): the answer's text."""
        return (f"planning job {self.job}" if self.is_job_planning() else
                "no shift running" if self.is_idle() else f"the shift is {self.state}")

    @staticmethod
    def _no_plan(plan: Plan) -> str:
        """The fault a job with no plan puts the cell in."""
        return f"job {plan.job}: no plan ({plan.status}): {plan.reason or 'no reason'}"
