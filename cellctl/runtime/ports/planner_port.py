"""The planner port: the cell chart's `PlanJob` out, the finished `Plan` in (DESIGN §8).

The Task Assignment layer runs off the scan thread (a worker process with its deadline,
`service.planning.WorkerPlanning`) or inline (the simulation, `InlinePlanning`); either way
the scan sees a port whose one event is a finished plan.
"""

from __future__ import annotations

from cellctl.core.model import Cell, Plan
from cellctl.runtime.ports.base import Port
from cellctl.runtime.service.planning import Planning
from statecharts.commands import PlanJob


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
