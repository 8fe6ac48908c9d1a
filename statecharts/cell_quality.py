"""updateJQ in the cell chart: the job's real human durations and its real c folded into the
shift's job-quality state, at the job's end and at a fault.

A mixin of `CellChart` (one concept apart from the level loop): the loop's `evaluate` runs
`update_quality`; a fault reports the quality of what really happened up to it, not the
previous job's (the formulas are the core's, cellctl/core/jobquality.py).
"""

from __future__ import annotations

from typing import Any

from cellctl.core.jobquality import HumanWork, metric_values, update_state
from cellctl.core.model import Cell, JobQualityState
from statecharts.commands import CellFault, JobEnded


class JobQuality:
    """The chart's job-quality fold (its triggers: `evaluate`, then `next_job`)."""

    cell: Cell
    jq: JobQualityState
    job: str | None
    work: list[HumanWork]
    t0: float
    now: float
    under_way: bool  # a job started and its quality not yet folded in
    _log: Any  # the chart's, as are `context`, `emit`, `next_job`

    def update_quality(self, event: Any) -> None:
        """updateJQ: the real human durations and the real c into the shift state."""
        assert self.job is not None
        c, metrics = self._fold_quality()
        self.emit(JobEnded(self.job, self.now, c, self.jq, metrics))
        self.next_job()

    def _emit_fault(self, reason: str, task: str | None) -> None:
        """CellFault with updateJQ over the human's work finished before the fault (a task
        cut by it is not done) and the job's real c up to now: the job's and the shift's
        quality is what really happened, not the previous job's."""
        if not self.under_way:
            self.emit(CellFault(reason, self.now, task))
            return
        _, metrics = self._fold_quality()
        self.emit(CellFault(reason, self.now, task, self.jq, metrics))

    def _fold_quality(self) -> tuple[float, dict[str, float]]:
        """updateJQ over the job so far (its human work, its real c) into the shift state;
        the job's c and each metric's new K0."""
        self.under_way = False
        c = self.now - self.t0
        self.jq = update_state(self.cell, self.jq, self.work, c)
        metrics = metric_values(self.cell, self.jq)
        self._log.info("job quality", c=round(c, 3), metrics=metrics, **self.context())
        return c, metrics
