"""Windows of a plan re-planned exactly (window.py) against the brute force and the plan's rules."""

from __future__ import annotations

import time

import pytest
from brute import brute_force
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from plan_checks import assert_valid, one_task_per_level, plan_of_groups
from strategies import small_cells, states

import cellctl.core.assignment.window as window
from cellctl.core.assignment.instance import build_instance
from cellctl.core.assignment.solve import evaluate, solve_instance
from cellctl.core.model import Agent, JobQualityState
from cellctl.core.randomjobs import random_cell


@pytest.mark.parametrize("window_tasks", [3, 100])
@settings(max_examples=60, deadline=None, suppress_health_check=[
    HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_windows_keep_the_plan_valid_and_never_beat_the_optimum(
        monkeypatch: pytest.MonkeyPatch, window_tasks: int, data: st.DataObject) -> None:
    """Small windows: valid, no worse than the start, no better than the brute force; one
    window over the whole job: the brute force's optimum."""
    monkeypatch.setattr(window, "WINDOW_TASKS", window_tasks)
    monkeypatch.setattr(window, "WINDOW_S", 30.0)
    cell = data.draw(small_cells(min_tasks=2, max_tasks=7))
    state = data.draw(states(cell))
    inst = build_instance(cell, "J", state)
    start = one_task_per_level(inst)
    _, start_obj, metrics = evaluate(inst, start)
    assume(all(v.value <= v.bound + 1e-9 for v in metrics.values()))
    expected = brute_force(cell, "J", state)
    assert expected is not None  # the start is a valid plan
    out = window.improve_by_windows(inst, start, time.perf_counter() + 60,
                                    lambda w, g: evaluate(w, g)[1])
    plan = plan_of_groups(inst, out)
    assert_valid(cell, plan, state)
    assert plan.objective <= start_obj + 1e-9
    assert plan.objective >= expected[0] - 1e-6
    if window_tasks >= len(inst.tasks):
        assert plan.objective == pytest.approx(expected[0], abs=1e-6)


def test_a_window_scores_its_share_of_the_whole_plan() -> None:
    """The window's objective + the rest's costs and cycle time / t_Amax = the plan's."""
    cell = random_cell(20, 3)
    inst = build_instance(cell, next(iter(cell.jobs)))
    plan = solve_instance(inst, time_limit_s=5)
    groups = [(lv.human, lv.robot) for lv in plan.levels]
    for a in range(len(groups)):
        for b in range(a, len(groups)):
            win = window.window_instance(inst, groups, a, b)
            rest = groups[:a] + groups[b + 1:]
            cost = sum(inst.cost[Agent.HUMAN, t] for h, _ in rest for t in h) + sum(
                inst.cost[Agent.ROBOT, t] for _, r in rest for t in r)
            c = sum(lv.cycle_time for k, lv in enumerate(plan.levels) if not a <= k <= b)
            share = evaluate(win, groups[a:b + 1])[1]
            assert share + cost + c / inst.t_amax == pytest.approx(plan.objective, abs=1e-9)


@pytest.mark.parametrize(("polish", "windows"), [(True, True), (True, False), (False, True),
                                                 (False, False)])
def test_big_jobs_get_valid_plans_from_the_polish(polish: bool, windows: bool) -> None:
    """A 40-task job under the 2 s deadline: a valid plan and a gap, with and without the
    re-planning and the windows (which is better is the bench's to measure, not a test's)."""
    cell = random_cell(40, 1)
    job = next(iter(cell.jobs))
    inst = build_instance(cell, job)
    plan = solve_instance(inst, time_limit_s=2.0, polish=polish, windows=windows)
    assert plan.status in ("feasible", "optimal"), plan.reason
    assert plan.gap is not None and 0 <= plan.gap < 1
    assert_valid(cell, plan, JobQualityState())


