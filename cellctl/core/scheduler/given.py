"""A nominal schedule given by hand (a scenario's `[plans.JOB]`) as a Plan.

An experiment is reproduced with the schedule it was run with: the paper's J1 runs with
S_H={[T7,T8,T5],[T9]}, S_R={[T3,T4,T6],[T1,T2]}, one of several optimal plans, while the MILP
may return another. The plan is scored by the planner's own score (core/score.py: cost plus
c / t_Amax, level cycle times at the nominal loads) from the job quality it starts from, as
written: no pause is added to it.
"""

from __future__ import annotations

from collections.abc import Sequence
from itertools import zip_longest

from cellctl.core.assignment.instance import build_instance
from cellctl.core.model import Cell, JobQualityState, Plan
from cellctl.core.score import evaluate

Levels = Sequence[Sequence[str]]


def given_plan(cell: Cell, job: str, human: Levels, robot: Levels,
               state: JobQualityState) -> Plan:
    """The plan of a schedule written out by hand; empty levels are dropped."""
    groups = list(zip_longest(human, robot, fillvalue=()))
    levels, objective, metrics = evaluate(build_instance(cell, job, state), groups, pause=False)
    return Plan.scored(job, "feasible", levels, objective, metrics, solver="scenario",
                       solve_time_s=0.0, gap=None)
