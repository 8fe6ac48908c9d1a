"""The planner port: the cell chart's `PlanJob` out, the finished `Plan` in (DESIGN §8).

The Task Assignment layer runs off the scan thread (a worker process with its deadline,
`service.planning.WorkerPlanning`) or inline (the simulation, `InlinePlanning`); either way
the scan sees a port whose one event is a finished plan.
"""

from __future__ import annotations

from typing import Protocol

from cellctl.core.model import Cell, JobQualityState, Plan, Planner
from cellctl.runtime.ports.base import Port
from statecharts.commands import PlanJob


class Planning(Protocol):
    def submit(self, cell: Cell, job: str, state: JobQualityState) -> None: ...
    def poll(self) -> Plan | None: ...
    @property
    def busy(self) -> bool: ...
    def close(self) -> None: ...


class InlinePlanning:
    """The planner called in the scan that asks (virtual time: deterministic, instant)."""

    def __init__(self, planner: Planner) -> None:
        self.planner = planner
        self._plan: Plan | None = None

    def submit(self, cell: Cell, job: str, state: JobQualityState) -> None:
        self._plan = self.planner(cell, job, state)

    def poll(self) -> Plan | None:
        plan, self._plan = self._plan, None
        return plan

    @property
    def busy(self) -> bool:
        return False

    def close(self) -> None:
        return None


class PlannerPort(Port[Plan, PlanJob]):
    """The planning worker as the scan sees it."""

    name = "planner"

    def __init__(self, cell: Cell, planning: Planning) -> None:
        self.cell = cell
        self.planning = planning

    def poll(self, now: float) -> tuple[Plan, ...]:
        plan = self.planning.poll()
        return () if plan is None else (plan,)

    def apply(self, command: PlanJob) -> None:
        self.planning.submit(self.cell, command.job, command.state)
