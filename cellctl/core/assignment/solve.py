"""Solve one job's Task Assignment under a deadline and turn the solution into a Plan.

A plan is needed between two jobs, so the solver runs under `time_limit_s` and returns its best
plan with the gap (status "feasible") when it cannot prove optimality in time. The plan is
post-processed so that it does not depend on solver noise: empty levels dropped, tasks in job
order within a level, each level's cycle time its largest load, and the pause an average metric
needs added at the end of the job; the objective and the metrics are recomputed from that plan.

The order within the deadline (strong formulation): the sums that decide feasibility
(reason.necessary_conditions), an infeasible job answered at once; the exact search over the
job's ideals (exact.py) with up to EXACT_SHARE of the time, which answers alone when it proves
the optimum (chain-like jobs, the paper's); else the MILP from a local-search start, its gap
taken against the best of CBC's bound, simple_bound, the exact search's bound and the agents'
loads bound (loads.py), computed after it when it did not prove the plan (a start returned for
want of time for the MILP has the gap without the loads bound). When the exact search
enumerated the job's ideals but did not prove it, the start is polished first (polish.py: exact
re-planning with the loaded tasks kept, and windows). A proven MILP optimum is then made
canonical (canonical.py); on big jobs a plan the MILP has not proven is polished in the time
left. A model too big to build in the time left (model_terms) is not built: the start is
polished until the deadline instead (_without_milp). The plan's "solver" stays the configured
MILP solver.
"""

from __future__ import annotations

import math
import time

import mip

from cellctl.core.assignment.bounds import relative_gap, simple_bound
from cellctl.core.assignment.canonical import fewest_levels, min_levels, objective_cap
from cellctl.core.assignment.exact import ExactResult, solve_exact
from cellctl.core.assignment.formulation import (
    BuildTimeout,
    Formulation,
    SolverUnavailable,
    build,
    level_ranges,
    load_solver,
    max_levels,
    model_terms,
)
from cellctl.core.assignment.groups import Chosen, level_groups
from cellctl.core.assignment.instance import Instance, build_instance
from cellctl.core.assignment.loads import load_bound
from cellctl.core.assignment.polish import as_start
from cellctl.core.assignment.polish import polish as polished_groups
from cellctl.core.assignment.reason import infeasibility_reason, necessary_conditions
from cellctl.core.assignment.start import start_plan
from cellctl.core.model import (
    Cell,
    JobQualityState,
    Level,
    MetricValue,
    Plan,
)
from cellctl.core.score import evaluate, within_bounds

__all__ = ["SolverUnavailable", "solve_job", "solve_instance", "evaluate", "simple_bound"]

_EPS = 1e-6
_MIN_SOLVE_S = 0.01  # less than this for CBC and it rarely gets past its preprocessing
_READBACK_S = 0.005  # reading the solution back and post-processing it
_MIN_EXACT_S = 0.02  # less time than this left: no exact search
EXACT_SHARE = 0.7  # of the time left after the start: the exact search's, then the MILP's
_CANONICAL_MIN_S = 0.5  # the fewest-levels solve gets at least this, time allowing
POLISH_SHARE = 0.5  # of the time left after the start, at most, for polishing it (polish.py)
POLISH_BIG_MIN_TASKS = 25  # from here on the polish gets a share of the MILP's time ...
POLISH_SHARE_BIG = 0.35  # ... this (measured on the 40-task family, windows alone: gaps
# 1.4-3.3 % -> 0.6-2.0 %; with the re-planning 0.53-0.85 %)
_MILP_ROOT_S = 0.9  # CBC gets at least this when the polish runs after it ...
_MIN_POLISH_S = 0.2  # ... and the polish at least this
LOADS_SHARE = 0.15  # of the time left before the MILP, kept for loads.py's bound after it
_BUILD_S_PER_VAR = 1.5e-4  # measured ~1e-4 s per level variable (python-mip), with margin
_POLISH_MARGIN_S = 0.15  # the polish without the MILP ends this much before its deadline
_BUILD_S_PER_TERM = 8e-6  # measured 4-11 us per constraint term (model_terms), loaded machine
BUILD_SHARE = 0.5  # a model whose building would take more of the time left is not built:
# the plan is then polished instead (measured: 2.6 s for a sparse 100-task job, 10 s for a
# 100-task job with 2.5 predecessors a task, 60 s at 200)
_BUILD_SMALL_S = 0.5  # ... unless it takes less than this (a 40-task job: ~0.35 s): CBC from a
# polished start proves such jobs in a fraction of a second
LOCAL_SEARCH_MAX_TASKS = 120  # the start's local search moves a task over every level, each
# move scored over the whole job: past this one move can take longer than the deadline's slack


def solve_job(cell: Cell, job: str, state: JobQualityState | None = None, *,
              solver: str | None = None, time_limit_s: float | None = None,
              formulation: str | None = None) -> Plan:
    """Plan `job` from the job-quality state `state` (defaults from the cell's [assignment])."""
    inst = build_instance(cell, job, state)
    return solve_instance(
        inst, solver=solver or cell.assignment.solver,
        time_limit_s=time_limit_s if time_limit_s is not None else cell.assignment.time_limit_s,
        formulation=formulation or cell.assignment.formulation)


def solve_instance(inst: Instance, *, solver: str = "cbc", time_limit_s: float = 5.0,
                   formulation: str = "strong", warm_start: bool = True,
                   canonical: bool = True, exact: bool = True, polish: bool = True,
                   windows: bool = True, loads: bool = True) -> Plan:
    """Solve `inst` within `time_limit_s`, which covers the whole call after the solver is loaded.

    That is the starting plan (greedy, then local search), building the model, CBC and
    reading its plan back. When too little time is left for the model to be built and solved,
    the starting plan is returned as it is (status "feasible", gap against simple_bound).
    A proven optimum is then made canonical within the same deadline (fewest levels, fixed
    tie-break: canonical.py) unless `canonical` is False. With `exact` (and the strong
    formulation) the exact search (exact.py) runs first and answers when it proves the optimum.
    With `polish`, a start on a job whose ideals the exact search enumerated is polished
    before the MILP (polish.py: re-planning with the loaded tasks kept, windows), for up to
    POLISH_SHARE of the time left; on big jobs the MILP leaves POLISH_SHARE_BIG of its time to
    polishing its plan when it has not proven it optimal (`windows` alone: by windows only,
    the planner before the re-planning). With `loads`
    (and the strong formulation) the agents' whole loads give a lower bound (loads.py) for
    the gap. Not as a cut objective >= bound in the MILP: measured on the 40-task family,
    CBC's plans at 2 s then swing either way with the bound's value (random-40-0: 26.42 with
    the cut at 26.22, 28.19 at 26.30, 26.69 without).
    """
    load_solver(solver)
    t0 = time.perf_counter()
    deadline = t0 + time_limit_s
    strong = formulation == "strong"
    if strong:  # the sums that decide feasibility (reason.py): an infeasible job at once
        why = necessary_conditions(inst)
        if why is not None:
            return _infeasible(inst, solver, t0, why)
    start = None
    ex = None
    lower = 0.0  # a lower bound on the objective from the exact search, when it ran
    loads = loads and warm_start and strong
    if warm_start and strong:
        # the exact search first, bounded by the greedy plan: on the jobs it suits it proves
        # the optimum before a local search would have finished
        greedy = start_plan(inst, max_levels(inst))
        if exact and deadline - time.perf_counter() > _MIN_EXACT_S:
            ex = solve_exact(inst, _objective_of(inst, greedy), time.perf_counter()
                             + EXACT_SHARE * (deadline - time.perf_counter()))
            if ex.proven:
                return _exact_plan(inst, ex, solver, t0)
            lower = ex.lower_bound
        start = greedy if len(inst.tasks) > LOCAL_SEARCH_MAX_TASKS else start_plan(
            inst, max_levels(inst), budget_s=min(0.3, 0.15 * (deadline - time.perf_counter())))
        ideals = None if ex is None else ex.ideals
        if polish and start is not None and ideals is not None:
            polished = as_start(inst, polished_groups(
                inst, level_groups(inst, start),
                time.perf_counter() + POLISH_SHARE * (deadline - time.perf_counter()),
                ideals, ex.job, windows=windows))
            if polished is not None:
                start = polished
        left = deadline - time.perf_counter()
        if start is not None and (left < build_estimate_s(inst) + _MIN_SOLVE_S or model_terms(
                inst) * _BUILD_S_PER_TERM > max(BUILD_SHARE * left, _BUILD_SMALL_S)):
            return _without_milp(inst, start, solver, t0, deadline, lower, ex,
                                 polish=polish or windows, replanning=polish, windows=windows,
                                 loads=loads)
    reserve = LOADS_SHARE * (deadline - time.perf_counter()) if loads else 0.0
    try:
        f = build(inst, formulation, solver, deadline=deadline - reserve - _MIN_SOLVE_S)
    except BuildTimeout:
        if start is None:  # the plain model (the bench's baseline) has no plan of its own
            return Plan.none(inst.job, "error",
                             f"no plan found within the time limit of {time_limit_s:g} s "
                             "(the model could not be built in time)",
                             solver=solver, solve_time_s=time.perf_counter() - t0)
        return _without_milp(inst, start, solver, t0, deadline, lower, ex, polish=False,
                             loads=loads)
    if start is not None:
        f.model.start = [(v, 1.0 if k in start else 0.0) for k, v in f.x.items()]
        if deadline - time.perf_counter() < _MIN_SOLVE_S:
            quick = _start_only(inst, start, solver, t0, lower)
            if quick is not None:
                return quick
    # loads.py's bound only serves the gap of a plan the MILP does not prove: its time is kept
    # for after the MILP, which gets the rest
    reserve = LOADS_SHARE * (deadline - time.perf_counter()) if loads else 0.0
    remaining = max(_MIN_SOLVE_S, deadline - time.perf_counter() - _READBACK_S - reserve)
    after = (polish or windows) and formulation == "strong" and len(
        inst.tasks) >= POLISH_BIG_MIN_TASKS
    if after:  # the polish's share of the time comes after CBC's, which keeps enough for
        # its root node: its bound there is the gap's (measured ~0.5-0.8 s on 40 tasks, loaded)
        remaining = max(_MIN_SOLVE_S, (1.0 - POLISH_SHARE_BIG) * remaining,
                        min(_MILP_ROOT_S, remaining - _MIN_POLISH_S))
    status = f.model.optimize(max_seconds=remaining)
    elapsed = time.perf_counter() - t0

    if start is None and status in (mip.OptimizationStatus.INFEASIBLE,
                                    mip.OptimizationStatus.INT_INFEASIBLE):
        # (with a start the job passed necessary_conditions: it has a plan, the start)
        return Plan.none(inst.job, "infeasible", infeasibility_reason(inst), solver=solver,
                         solve_time_s=elapsed)
    opt = status == mip.OptimizationStatus.OPTIMAL
    candidates = []
    if opt or status == mip.OptimizationStatus.FEASIBLE:
        candidates.append({k for k, v in f.x.items() if v.x is not None and v.x > 0.5})
    if start is not None and not opt:
        # CBC may run out of time before it has taken the start in: the start is a valid plan
        candidates.append(start)
    if not candidates:
        reason = ("no plan found within the time limit of "
                  f"{time_limit_s:g} s" if status == mip.OptimizationStatus.NO_SOLUTION_FOUND
                  else f"solver ended with status {status.name}")
        return Plan.none(inst.job, "error", reason, solver=solver, solve_time_s=elapsed)

    plans = [(evaluate(inst, level_groups(inst, chosen)), chosen) for chosen in candidates]
    plans = [p for p in plans if within_bounds(p[0][2])]
    if not plans:
        return Plan.none(inst.job, "error",
                         f"solver ended with status {status.name} and no valid plan",
                         solver=solver, solve_time_s=elapsed)
    (plan_levels, objective, metrics), chosen = min(plans, key=lambda e: e[0][1])
    if after and not opt:
        better = evaluate(inst, polished_groups(
            inst, level_groups(inst, chosen), deadline - _READBACK_S - reserve,
            None if ex is None else ex.ideals, None if ex is None else ex.job,
            replanning=polish, windows=windows))
        if within_bounds(better[2]) and better[1] < objective:
            plan_levels, objective, metrics = better
        elapsed = time.perf_counter() - t0
    if opt and canonical:
        # the second solve gets no longer than the first took: proving a level count can cost
        # far more than the plan (measured: 18 s on a 12-task job solved in 0.2 s)
        budget = min(deadline - time.perf_counter(), max(_CANONICAL_MIN_S, elapsed))
        better = _canonical(inst, f, chosen, objective, budget)
        if better is not None:
            plan_levels, objective, metrics = better
        elapsed = time.perf_counter() - t0
    gap = 0.0
    if not opt and loads:
        lower = max(lower, load_bound(inst, objective, deadline - _READBACK_S))
        elapsed = time.perf_counter() - t0
    if not opt:
        bound = f.model.objective_bound  # CBC says 1.8e308 when it has proven nothing yet
        if bound is None or not math.isfinite(bound) or bound > objective + _EPS:
            bound = 0.0
        gap = relative_gap(objective, max(bound, simple_bound(inst), lower))
    return Plan.scored(inst.job, "optimal" if opt else "feasible", plan_levels, objective,
                       metrics, solver=solver, solve_time_s=elapsed, gap=gap)


def _infeasible(inst: Instance, solver: str, t0: float, reason: str) -> Plan:
    return Plan.none(inst.job, "infeasible", reason, solver=solver,
                     solve_time_s=time.perf_counter() - t0)


def _without_milp(inst: Instance, start: Chosen, solver: str, t0: float,
                  deadline: float, lower: float, ex: ExactResult | None, *, polish: bool,
                  replanning: bool = True, windows: bool = True, loads: bool = True) -> Plan:
    """The plan when the model cannot be built in time: `start` polished until the deadline
    (less loads.py's share, for the gap's bound), its gap against the best bound known."""
    groups = level_groups(inst, start)
    left = deadline - time.perf_counter()
    reserve = LOADS_SHARE * left if loads else 0.0
    if polish:  # its steps stop at their deadline, some a numpy pass after it: a margin
        groups = polished_groups(inst, groups, deadline - _READBACK_S - reserve
                                 - min(_POLISH_MARGIN_S, 0.1 * max(0.0, left)),
                                 None if ex is None else ex.ideals,
                                 None if ex is None else ex.job,
                                 replanning=replanning, windows=windows)
    plan_levels, objective, metrics = evaluate(inst, groups)
    if not within_bounds(metrics):  # never: the polish keeps plans valid; the start then
        plan_levels, objective, metrics = evaluate(inst, level_groups(inst, start))
    if loads:
        lower = max(lower, load_bound(inst, objective, deadline - _READBACK_S))
    gap = relative_gap(objective, max(simple_bound(inst), lower))
    return Plan.scored(inst.job, "feasible", plan_levels, objective, metrics, solver=solver,
                       solve_time_s=time.perf_counter() - t0, gap=gap)


def _objective_of(inst: Instance, chosen: Chosen | None) -> float | None:
    """A valid plan's objective, or None (no plan, or one that breaks a metric's bound)."""
    if chosen is None:
        return None
    _, objective, metrics = evaluate(inst, level_groups(inst, chosen))
    return objective if within_bounds(metrics) else None


def _exact_plan(inst: Instance, ex: ExactResult, solver: str, t0: float) -> Plan:
    """The exact search's proven answer as a Plan (optimal, or infeasible with the reason)."""
    if ex.groups is None:
        return Plan.none(inst.job, "infeasible", infeasibility_reason(inst), solver=solver,
                         solve_time_s=time.perf_counter() - t0)
    plan_levels, objective, metrics = evaluate(inst, ex.groups)
    return Plan.scored(inst.job, "optimal", plan_levels, objective, metrics, solver=solver,
                       solve_time_s=time.perf_counter() - t0, gap=0.0)


def _canonical(inst: Instance, f: Formulation, chosen: Chosen,
               objective: float, seconds: float
               ) -> tuple[tuple[Level, ...], float, dict[str, MetricValue]] | None:
    """The optimal plan with the fewest levels and the fixed tie-break (canonical.py)."""
    if seconds < _MIN_SOLVE_S or len({lv for _, _, lv in chosen}) <= min_levels(inst):
        return None
    res = fewest_levels(inst, f, chosen, objective, seconds - _READBACK_S)
    if res is None:
        return None
    ev = evaluate(inst, level_groups(inst, res[0]))
    if not within_bounds(ev[2]) or ev[1] > objective_cap(objective):
        return None
    return ev


def build_estimate_s(inst: Instance) -> float:
    """About how long building the strong model takes: it grows with its level variables."""
    rng = level_ranges(inst, max_levels(inst))
    return _BUILD_S_PER_VAR * sum(len(inst.agents(i)) * len(rng[i]) for i in inst.tasks)


def _start_only(inst: Instance, start: Chosen, solver: str,
                t0: float, lower: float = 0.0) -> Plan | None:
    """The starting plan as the answer when the deadline leaves no time for the MILP."""
    plan_levels, objective, metrics = evaluate(inst, level_groups(inst, start))
    if not within_bounds(metrics):
        return None
    gap = relative_gap(objective, max(simple_bound(inst), lower))
    return Plan.scored(inst.job, "feasible", plan_levels, objective, metrics, solver=solver,
                       solve_time_s=time.perf_counter() - t0, gap=gap)
