"""`cellctl study`: paired virtual-time shifts, one per seed, run under every policy.

A shift is the cell's shift (or one random cell's job) with seeded real times and events from
a family (study_families.py); every policy runs the same shift, so each policy is compared
with plain level-by-level execution ("off", the baseline) shift by shift. The plans use
nominal times, so a job planned from the same job-quality state is solved once and the plan
serves every policy (the MILP is the slow part). Per shift two limits come from the baseline's
execution: the simple bound max(human work, robot work, longest precedence path, the plan's
pause) per job (study_bound.py), and the clairvoyant limit — the shortest makespan knowing
every real duration in advance, same agents, no levels, the rest the metrics need
(study_limit.py). Each run also carries its job quality (study_quality.py).
"""

from __future__ import annotations

import multiprocessing as mp
import os
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, replace
from typing import Any

from cellctl import logs
from cellctl.core.model import AGENTS, Cell, JobQualityState, Plan, SchedulerConfig
from cellctl.core.scenario import Scenario
from cellctl.runtime.sim.simulate import simulate
from cellctl.study.bound import shift_bound
from cellctl.study.families import FAMILIES, shift_scenario, study_random_cell
from cellctl.study.limit import shift_limit
from cellctl.study.plan import node_limited_plan
from cellctl.study.quality import job_quality

_log = logs.get_logger("cellctl.study.runner")

BASELINE = "off"
DEFAULT_POLICIES = ("off", "paper", "scaled", "ahead", "fill", "off+lookahead",
                    "ahead+lookahead", "fill+lookahead")
KINDS = ("cell", "random")
STUDY_SCAN_MS = 50.0  # the study's scan period (ms), the same for every policy
MAX_TIME_FACTOR = 20.0  # a shift running past this many times its plans' c has stalled


@dataclass(frozen=True)
class Policy:
    """A study policy: a `[scheduler]` setting; "off" is the runner's --no-reschedule."""

    name: str
    config: SchedulerConfig
    reschedule: bool = True


def parse_policy(name: str) -> Policy:
    """"off" | "paper" | "scaled" | "ahead" | "fill", optionally "+lookahead"."""
    from cellctl.core.model import RESCHEDULE_POLICIES

    base, _, extra = name.partition("+")
    if base not in RESCHEDULE_POLICIES or extra not in ("", "lookahead"):
        raise ValueError(f"unknown policy {name!r}: one of {', '.join(RESCHEDULE_POLICIES)}, "
                         "optionally with +lookahead")
    look = extra == "lookahead"
    if base == "off" and not look:
        return Policy(name, SchedulerConfig("off", False), reschedule=False)
    return Policy(name, SchedulerConfig(base, look))


@dataclass(frozen=True)
class Unit:
    """One paired shift index: every family and policy of it runs in one worker, so a
    random cell is planned once."""

    kind: str  # cell | random
    index: int
    seed: int
    families: tuple[str, ...]
    policies: tuple[str, ...]
    scan_ms: float | None = None  # the study's scan period (None: the cell's own)
    fits: tuple[tuple[str, str, float, float], ...] = ()  # --durations-from (study_fits.py)


_PLANS: dict[tuple[Any, ...], Plan] = {}  # per worker process: (cell, job, state) -> plan
_CELL: Cell | None = None  # the given cell, set in each worker


def _state_key(state: JobQualityState) -> tuple[Any, ...]:
    return tuple(sorted((k, round(v.k0, 9), round(v.t_e, 6), round(v.t_m, 6))
                        for k, v in state.metrics.items()))


def cached_planner(cell: Cell, job: str, state: JobQualityState) -> Plan:
    """The MILP (node-limited: study_plan.py), once per (cell, job, job-quality state) in
    this process."""
    key = (cell.name, len(cell.tasks), job, _state_key(state))
    plan = _PLANS.get(key)
    if plan is None:
        plan = node_limited_plan(cell, job, state)
        _PLANS[key] = plan
    return plan


def clear_plans() -> None:
    """Empty this process's plan cache (the bench's rounds each plan their cells afresh)."""
    _PLANS.clear()


def _random_cell(index: int, seed: int) -> Cell:
    """Random cell number `index` whose job has a plan (infeasible ones are skipped)."""
    for k in range(50):
        cell = study_random_cell(seed * 1000 + index + 1_000_003 * k)
        if cached_planner(cell, cell.shift[0], JobQualityState()).ok:
            return cell
    raise RuntimeError(f"no feasible random cell for shift {index}")


def run_unit(unit: Unit) -> list[dict[str, Any]]:
    """Every family and policy of one shift index: one record per (family, shift).

    The baseline runs first, planning each job from the real job quality as `sim` does;
    every other policy then runs the baseline's plans, so the pair differs in the scheduler
    alone (a shorter job would otherwise change the next job's plan through its job
    quality, an effect of the metrics' feedback, not of rescheduling)."""
    logs.configure("error")
    cell = _random_cell(unit.index, unit.seed) if unit.kind == "random" else _CELL
    assert cell is not None
    if unit.scan_ms is not None:
        cell = replace(cell, scan_period_ms=unit.scan_ms)
    limit = MAX_TIME_FACTOR * _nominal_c(cell)
    out = []
    for family in unit.families:
        scenario = shift_scenario(cell, family, unit.seed * 100_000 + unit.index,
                                  unit.fits if unit.kind == "cell" else ())
        plans: list[Plan] = []

        def record(c: Cell, job: str, state: JobQualityState,
                   plans: list[Plan] = plans) -> Plan:
            plans.append(cached_planner(c, job, state))
            return plans[-1]

        runs: dict[str, dict[str, Any]] = {}
        bound: float | None = None
        order: float | None = None
        clair: float | None = None
        clair_unproven = 0
        for name in _baseline_first(unit.policies):
            pol = parse_policy(name)
            c = replace(cell, scheduler=replace(pol.config, rest=cell.scheduler.rest))
            planner = record if name == BASELINE else sequence_planner(plans)
            r = simulate(c, scenario, planner=planner, reschedule=pol.reschedule,
                         max_time_s=limit).result
            runs[name] = _measures(cell, r)
            if name == BASELINE:
                bound = shift_bound(cell, r)
                order = shift_bound(cell, r, human_order=True)
                if not r["shift"].get("fault"):
                    clair, _, clair_unproven = shift_limit(cell, r)
        out.append({"kind": unit.kind, "family": family, "index": unit.index,
                    "cell": cell.name, "n_tasks": len(cell.tasks), "bound": bound,
                    "bounds": {m.name: m.bound for m in cell.metrics},
                    "order_bound": order, "limit": clair, "limit_unproven": clair_unproven,
                    "unproven": sum(1 for p in plans if p.status != "optimal"),
                    "scenario": scenario_json(scenario),
                    "plans": [p.to_json() for p in plans], "runs": runs})
    return out


def scenario_json(sc: Scenario) -> dict[str, Any]:
    """The shift's real times and events in the scenario file's shape (DESIGN §5), so that
    another simulator can run the same shift."""
    events = []
    for e in sc.events:
        when: dict[str, Any] = {"at": e.when.at} if e.when.kind == "at" \
            else {e.when.kind: e.when.task}
        events.append({"job": e.job, "when": when, "delay": e.delay, "source": e.source.value,
                       "message": e.message, "task": e.task})
    return {"seed": sc.seed, "human": {"durations": dict(sc.human_durations)},
            "robot": {"durations": dict(sc.robot_durations)}, "events": events}


def _baseline_first(policies: Sequence[str]) -> list[str]:
    return [BASELINE] + [p for p in policies if p != BASELINE]


def sequence_planner(plans: Sequence[Plan]) -> Callable[[Cell, str, JobQualityState], Plan]:
    """The given plans, one per job of the shift in turn (the baseline's plans)."""
    it = iter(plans)

    def plan(cell: Cell, job: str, state: JobQualityState) -> Plan:
        p = next(it, None)
        if p is None or p.job != job:
            raise RuntimeError(f"the baseline planned no job {job} here")
        return p

    return plan


def _nominal_c(cell: Cell) -> float:
    """A generous scale of a shift's length: every task of every job at its slower time."""
    total = 0.0
    for job in cell.shift:
        for t in cell.job_tasks(job):
            total += max(t.time(a) for a in AGENTS if t.able(a))
    return max(total, 60.0)


def _measures(cell: Cell, r: dict[str, Any]) -> dict[str, Any]:
    jobs = r["jobs"]
    quality = [r["shift"]["metrics"][m.name] / m.bound for m in cell.metrics]
    return {
        "makespan": r["shift"]["makespan"],
        "idle_human": round(sum(j["idle"]["human"] for j in jobs), 6),
        "idle_robot": round(sum(j["idle"]["robot"] for j in jobs), 6),
        "quality": round(max(quality), 6) if quality else None,
        "pauses": sum(1 for j in jobs for e in j["timeline"] if e["outcome"] == "pause"),
        "fault": r["shift"].get("fault"),
        **job_quality(cell, r),
    }


def units(kinds: Sequence[str], shifts: int, seed: int, families: Sequence[str],
          policies: Sequence[str], scan_ms: float | None = None,
          fits: tuple[tuple[str, str, float, float], ...] = ()) -> list[Unit]:
    return [Unit(k, i, seed, tuple(families), tuple(policies), scan_ms, fits)
            for i in range(shifts) for k in kinds]


def set_cell(cell: Cell | None) -> None:
    """The given cell of this worker process (the pool's initializer, a Dask task)."""
    global _CELL
    _CELL = cell
    logs.configure("error")


_init = set_cell


def run_units(cell: Cell | None, todo: Sequence[Unit], jobs: int,
              progress: Callable[[int], None] | None = None) -> Iterator[dict[str, Any]]:
    """Run the units on `jobs` worker processes (1: in this process); records as they end."""
    if jobs <= 1:
        _init(cell)
        for u in todo:
            yield from run_unit(u)
            if progress:
                progress(1)
        return
    ctx = mp.get_context("spawn")  # no fork of a process that may hold solver state
    # Pool's context manager terminates the workers on the way out, also on an error or an
    # interrupt, so no worker outlives the study
    with ctx.Pool(jobs, initializer=_init, initargs=(cell,)) as pool:
        for recs in pool.imap_unordered(run_unit, todo):
            yield from recs
            if progress:
                progress(1)


def check_families(names: Sequence[str]) -> None:
    bad = [f for f in names if f not in FAMILIES]
    if bad:
        raise ValueError(f"unknown family {', '.join(bad)} (one of {', '.join(FAMILIES)})")


def default_jobs() -> int:
    return max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity")
               else os.cpu_count() or 1)
