"""Re-planning with some agents kept (leveling.py) and the polished start (polish.py), against
the brute force; and the fact behind them on random-20-4."""

from __future__ import annotations

import itertools
import time

import pytest
from brute import brute_force, least_cycle_time
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from plan_checks import assert_valid, one_task_per_level, plan_of_groups
from strategies import small_cells, states

from cellctl.core.assignment import ideals
from cellctl.core.assignment.exact import solve_exact
from cellctl.core.assignment.instance import build_instance
from cellctl.core.assignment.leveling import band_ideals, loaded, replan
from cellctl.core.assignment.polish import as_start, polish
from cellctl.core.assignment.solve import evaluate, solve_instance
from cellctl.core.model import Agent, Cell, JobQualityState
from cellctl.core.randomjobs import random_cell

SETTINGS = settings(max_examples=60, deadline=None, suppress_health_check=[
    HealthCheck.too_slow, HealthCheck.function_scoped_fixture])


def _random_plan(cell: Cell, data: st.DataObject):
    """A valid plan with a drawn agent per task: the job's order, one task a level."""
    inst = build_instance(cell, "J", None)
    groups = []
    for t in inst.order():
        a = data.draw(st.sampled_from(inst.agents(t)))
        groups.append(((t,), ()) if a is Agent.HUMAN else ((), (t,)))
    return inst, groups


def _agents(groups) -> dict[str, Agent]:
    return {t: a for h, r in groups for a, ts in ((Agent.HUMAN, h), (Agent.ROBOT, r))
            for t in ts}


def _nominal_c(inst, groups) -> float:
    """Sum over levels of the longer agent's load (no pause)."""
    return sum(max(sum(inst.time[Agent.HUMAN, t] for t in h),
                   sum(inst.time[Agent.ROBOT, t] for t in r)) for h, r in groups)


def _assert_levels(inst, groups) -> None:
    """Every task once, with an able agent, no empty level, precedences kept."""
    placed = [t for h, r in groups for t in h + r]
    assert sorted(placed) == sorted(inst.tasks) and all(h or r for h, r in groups)
    assert all(inst.able(a, t) for t, a in _agents(groups).items())
    level = {t: k for k, (h, r) in enumerate(groups) for t in h + r}
    assert all(level[i] < level[j] for i, j in inst.edges)


def _setup(inst):
    job = ideals.Job(inst)
    order, avail = ideals.ideals(job, time.perf_counter() + 60)
    return job, order, avail


@SETTINGS
@given(data=st.data())
def test_keeping_every_agent_gives_the_least_cycle_time(data: st.DataObject) -> None:
    cell = data.draw(small_cells(min_tasks=1, max_tasks=7))
    inst, groups = _random_plan(cell, data)
    job, order, avail = _setup(inst)
    out = replan(job, order, avail, groups, job.full, time.perf_counter() + 60)
    assert _agents(out) == _agents(groups)
    _assert_levels(inst, out)
    assert _nominal_c(inst, out) == pytest.approx(least_cycle_time(cell, "J", _agents(groups)))


@SETTINGS
@given(data=st.data())
def test_keeping_the_loaded_agents_gives_the_best_plan_of_the_rest(data: st.DataObject) -> None:
    """Metrics aside (they are fixed with the loaded tasks): the least costs + c / t_Amax over
    every split of the other tasks, each scored by the brute force's best levels."""
    cell = data.draw(small_cells(min_tasks=1, max_tasks=6))
    inst, groups = _random_plan(cell, data)
    job, order, avail = _setup(inst)
    keep = loaded(job)
    kept = {t for k, t in enumerate(job.tasks) if keep >> k & 1}
    out = replan(job, order, avail, groups, keep, time.perf_counter() + 60)
    _assert_levels(inst, out)
    agents = _agents(out)
    assert all(agents[t] is a for t, a in _agents(groups).items() if t in kept)
    free = [t for t in inst.tasks if t not in kept]
    best = float("inf")
    for choice in itertools.product(*(inst.agents(t) for t in free)):
        assign = _agents(groups) | dict(zip(free, choice, strict=True))
        cost = sum(inst.cost[a, t] for t, a in assign.items())
        best = min(best, cost + least_cycle_time(cell, "J", assign) / inst.t_amax)
    cost = sum(inst.cost[a, t] for t, a in agents.items())
    assert cost + _nominal_c(inst, out) / inst.t_amax == pytest.approx(best)


@SETTINGS
@given(data=st.data())
def test_polish_keeps_the_plan_valid_and_never_beats_the_optimum(data: st.DataObject) -> None:
    cell = data.draw(small_cells(min_tasks=2, max_tasks=7))
    state = data.draw(states(cell))
    inst = build_instance(cell, "J", state)
    start = one_task_per_level(inst)
    _, start_obj, metrics = evaluate(inst, start)
    assume(all(v.value <= v.bound + 1e-9 for v in metrics.values()))
    expected = brute_force(cell, "J", state)
    assert expected is not None
    ex = solve_exact(inst, None, time.perf_counter())  # at its deadline: the ideals, no plan
    out = polish(inst, start, time.perf_counter() + 60, ex.ideals, ex.job)
    plan = plan_of_groups(inst, out)
    assert_valid(cell, plan, state)
    assert expected[0] - 1e-6 <= plan.objective <= start_obj + 1e-9
    chosen = as_start(inst, out)
    if chosen is not None:  # the MILP's start: the same plan
        assert {(a, t) for a, t, _ in chosen} == {(a, t) for t, a in _agents(out).items()}


# random-20-4's plan at 12.8133 that CBC (2 s) and the windows both stop at, and the optimum
# 12.73 (proven by CBC in ~6 s, and by CP-SAT): the same split of the loaded tasks
STUCK = [(("T16", "T17"), ("T11",)), (("T7", "T15"), ("T5",)),
         (("T3", "T8", "T10"), ("T6", "T13", "T18")),
         (("T1", "T2", "T4", "T19"), ("T9", "T12", "T14", "T20"))]


def test_random_20_4_the_stuck_plan_re_planned_is_the_optimum() -> None:
    cell = random_cell(20, 4)
    inst = build_instance(cell, next(iter(cell.jobs)), None)
    assert evaluate(inst, STUCK)[1] == pytest.approx(12.81333, abs=1e-4)
    job, order, avail = _setup(inst)
    out = replan(job, order, avail, STUCK, loaded(job), time.perf_counter() + 60)
    plan = plan_of_groups(inst, out)
    assert_valid(cell, plan, JobQualityState())
    assert plan.objective == pytest.approx(12.73)


@SETTINGS
@given(data=st.data())
def test_a_band_as_wide_as_the_job_holds_every_ideal(data: st.DataObject) -> None:
    cell = data.draw(small_cells(min_tasks=1, max_tasks=7))
    inst, groups = _random_plan(cell, data)
    job, order, avail = _setup(inst)
    band = band_ideals(job, groups, len(inst.tasks), time.perf_counter() + 60, 10**9)
    assert band is not None
    assert band[0] == order and band[1] == avail


@SETTINGS
@given(data=st.data())
def test_a_narrow_band_holds_the_plan_and_re_plans_it_validly(data: st.DataObject) -> None:
    """Every ideal the plan (one task a level) passes through is in the band, and each is
    closed under the predecessors; re-planning over the band keeps the plan valid and never
    makes it worse."""
    cell = data.draw(small_cells(min_tasks=1, max_tasks=7))
    inst, groups = _random_plan(cell, data)
    width = data.draw(st.integers(1, 3))
    job, _, _ = _setup(inst)
    order, avail = band_ideals(job, groups, width, time.perf_counter() + 60, 10**9)
    index = {t: k for k, t in enumerate(job.tasks)}
    done = 0
    for h, r in groups:
        for t in h + r:
            done |= 1 << index[t]
        assert done in avail
    for d in order:
        assert all(job.pred[k] & ~d == 0 for k in range(len(job.tasks)) if d >> k & 1)
    out = replan(job, order, avail, groups, job.full, time.perf_counter() + 60, band=True)
    _assert_levels(inst, out)
    assert _agents(out) == _agents(groups)
    assert _nominal_c(inst, out) <= _nominal_c(inst, groups) + 1e-9


def _layered_plan(cell: Cell, data: st.DataObject):
    """A valid plan with a drawn agent per task: one level per depth (several tasks a level)."""
    inst = build_instance(cell, "J", None)
    depth = inst.depths()
    groups = []
    for lv in range(1, max(depth.values(), default=0) + 1):
        tasks = [t for t in inst.tasks if depth[t] == lv]
        agents = {t: data.draw(st.sampled_from(inst.agents(t))) for t in tasks}
        groups.append((tuple(t for t in tasks if agents[t] is Agent.HUMAN),
                       tuple(t for t in tasks if agents[t] is Agent.ROBOT)))
    return inst, groups


@pytest.mark.parametrize("dense", [True, False])
@SETTINGS
@given(data=st.data())
def test_a_band_holds_a_plan_of_wide_levels_and_re_plans_it(
        monkeypatch: pytest.MonkeyPatch, dense: bool, data: st.DataObject) -> None:
    """Levels of several tasks, in the tables' dense and sorted forms: the plan's ideals are in
    the band, every level the shortest path tries leads to one of the band's ideals, and the
    re-planned plan is valid, keeps every agent and is no longer."""
    if not dense:
        monkeypatch.setattr(ideals, "DENSE_MAX_TASKS", 0)
    cell = data.draw(small_cells(min_tasks=1, max_tasks=7))
    inst, groups = _layered_plan(cell, data)
    job, _, _ = _setup(inst)
    width = data.draw(st.integers(max(len(h) + len(r) for h, r in groups), 8))
    order, avail = band_ideals(job, groups, width, time.perf_counter() + 60, 10**9)
    index = {t: k for k, t in enumerate(job.tasks)}
    done = 0
    for h, r in groups:
        for t in h + r:
            done |= 1 << index[t]
        assert done in avail
    for d in order:
        sub = avail[d]
        while sub:  # every non-empty subset of the available tasks
            assert d | sub in avail
            sub = (sub - 1) & avail[d]
    out = replan(job, order, avail, groups, job.full, time.perf_counter() + 60, band=True)
    _assert_levels(inst, out)
    assert _agents(out) == _agents(groups)
    assert _nominal_c(inst, out) <= _nominal_c(inst, groups) + 1e-9


@SETTINGS
@given(data=st.data())
def test_polish_over_a_band_keeps_the_plan_valid_and_never_beats_the_optimum(
        data: st.DataObject) -> None:
    """The big jobs' path: no ideals given, so the re-planning runs over a band."""
    cell = data.draw(small_cells(min_tasks=2, max_tasks=7))
    state = data.draw(states(cell))
    inst = build_instance(cell, "J", state)
    start = one_task_per_level(inst)
    _, start_obj, metrics = evaluate(inst, start)
    assume(all(v.value <= v.bound + 1e-9 for v in metrics.values()))
    expected = brute_force(cell, "J", state)
    assert expected is not None
    plan = plan_of_groups(inst, polish(inst, start, time.perf_counter() + 60))
    assert_valid(cell, plan, state)
    assert expected[0] - 1e-6 <= plan.objective <= start_obj + 1e-9


def test_a_job_beyond_the_masks_still_gets_a_plan() -> None:
    """70 tasks: no ideals fit in 64-bit masks, so no band; the windows and CBC still plan."""
    cell = random_cell(70, 0)
    inst = build_instance(cell, next(iter(cell.jobs)), None)
    job = ideals.Job(inst)
    assert band_ideals(job, [((), tuple(inst.order()))], 10, time.perf_counter() + 5,
                       10**9) is None
    plan = solve_instance(inst, time_limit_s=2.0)
    assert plan.status in ("feasible", "optimal"), plan.reason
    assert_valid(cell, plan, JobQualityState())
