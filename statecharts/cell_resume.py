"""A shift resumed from the journal, in the cell chart: the job under way goes on.

A mixin of `CellChart` (one concept apart from the level loop): the service reads the job's
execution, start, human work and job quality back from the journal (cellctl/runtime/service/
resume.py) and fires `resumed` with them; the chart takes them up as they were, and the tasks
that were in hand are at the front of their level again.
"""

from __future__ import annotations

from typing import Any

from cellctl.core.jobquality import HumanWork
from cellctl.core.model import Cell, JobQualityState, Plan
from cellctl.core.scheduler.dynamic import ScanInputs
from cellctl.core.scheduler.execution import Context, Execution, context
from statecharts.commands import JobStarted


class Resume:
    """The `resumed` trigger's callback (kwargs: position, state, plan, execution, t0,
    started, work)."""

    cell: Cell
    position: int
    jq: JobQualityState
    plan: Plan | None
    ctx: Context | None
    ex: Execution | None
    t0: float
    started: dict[str, float]
    work: list[HumanWork]
    robot_work: list[tuple[str, float]]
    robot_started: dict[str, float]
    under_way: bool
    _log: Any  # the chart's, as are `context`, `emit`, `_step`

    def resume_job(self, event: Any) -> None:
        """The job under way goes on from the execution it had (the tasks in hand are at the
        front of their level again), with its start, the human's work so far and the job
        quality it was planned from."""
        k = event.kwargs
        self.position, self.jq, self.plan = k["position"], k["state"], k["plan"]
        self.job = self.plan.job
        self.ctx = context(self.cell, self.plan.job)
        self.ex = k["execution"]
        self.t0, self.level = k["t0"], self.ex.level
        self.started, self.work = dict(k["started"]), list(k["work"])
        self.robot_work, self.robot_started = [], {}  # the robot's pace starts again
        self.under_way = True
        self._log.info("job resumed", finished=sorted(self.ex.finished), **self.context())
        self.emit(JobStarted(self.plan.job, self.position + 1, self.plan, self.t0))
        self._step(ScanInputs())
        for task, start in k["started"].items():  # a task confirmed again keeps its start
            if task in self.started:
                self.started[task] = start
