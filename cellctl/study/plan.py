"""The study's planner: the same MILP, stopped by a node limit instead of a deadline.

`cellctl sim` plans under the cell's time limit, so a job CBC cannot prove optimal in time gets
whatever plan the machine's load allowed. The study must give the same numbers for the same
seed on any machine, so it stops CBC after a fixed number of branch-and-bound nodes (one
thread, no time-budgeted warm start): the plan is a function of the job and its job-quality
state alone. The plan is post-processed and scored by the planner's own score (core/score.py).
"""

from __future__ import annotations

import time

import mip

from cellctl.core.assignment.formulation import build, load_solver
from cellctl.core.assignment.groups import level_groups
from cellctl.core.assignment.instance import build_instance
from cellctl.core.model import Cell, JobQualityState, Plan
from cellctl.core.score import evaluate

MAX_NODES = 50
MAX_SECONDS = 120.0  # only a guard against a hung solver; the node limit ends the search


def node_limited_plan(cell: Cell, job: str, state: JobQualityState,
                      max_nodes: int = MAX_NODES) -> Plan:
    """Plan `job` from `state` with CBC stopped after `max_nodes` nodes (deterministic)."""
    load_solver("cbc")
    t0 = time.perf_counter()
    inst = build_instance(cell, job, state)
    f = build(inst, "strong", "cbc")
    f.model.threads = 1
    f.model.verbose = 0
    status = f.model.optimize(max_nodes=max_nodes, max_seconds=MAX_SECONDS)
    elapsed = time.perf_counter() - t0
    chosen = {k for k, v in f.x.items() if v.x is not None and v.x > 0.5}
    if status not in (mip.OptimizationStatus.OPTIMAL, mip.OptimizationStatus.FEASIBLE) \
            or not chosen:
        bad = "infeasible" if status in (mip.OptimizationStatus.INFEASIBLE,
                                         mip.OptimizationStatus.INT_INFEASIBLE) else "error"
        return Plan.none(job, bad, f"CBC ended with {status.name} within {max_nodes} nodes",
                         solver="cbc", solve_time_s=elapsed)
    levels, objective, metrics = evaluate(inst, level_groups(inst, chosen))
    opt = status == mip.OptimizationStatus.OPTIMAL
    return Plan.scored(job, "optimal" if opt else "feasible", levels, objective, metrics,
                       solver="cbc", solve_time_s=elapsed, gap=0.0 if opt else None)
