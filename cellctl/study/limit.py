"""The clairvoyant limit of a shift, from its plain (`off`) run (DESIGN §9, §12 "Study").

Per job, in the shift's order: the shortest makespan of the run's done tasks, each on the agent
that finished it at its real duration (core/clairvoyant.py), then at least the rest the metrics
need (core/rest.py under the cell's `[scheduler] rest`: the real metrics' need, or the plan's
pause) from the job quality the clairvoyant shift has reached so far; updateJQ folds each job in
at its limit. Every policy is measured against this one denominator: a run that keeps the
agents and the rest rule cannot end a job earlier (each job's end is at least its predecessor's
end plus its makespan, and at least where its average metrics allow).
"""

from __future__ import annotations

from typing import Any

from cellctl.core.clairvoyant import clairvoyant_limit
from cellctl.core.model import Cell
from cellctl.study.bound import job_work, with_rest


def shift_limit(cell: Cell, result: dict[str, Any]) -> tuple[float, list[float], int]:
    """The shift's clairvoyant limit, each job's (seconds), and how many jobs' limits are
    not proven (CBC's node limit: their best bound stands in, still a lower bound)."""
    unproven = 0

    def makespan(j: dict[str, Any]) -> float:
        nonlocal unproven
        value, proven = clairvoyant_limit(job_work(j), cell.predecessors(j["job"]))
        unproven += not proven
        return value

    per_job = with_rest(cell, result, makespan)
    return round(sum(per_job), 6), per_job, unproven
