"""Property tests: every returned plan is a valid plan, whatever the cell."""

from __future__ import annotations

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from plan_checks import assert_valid
from strategies import small_cells, states

from cellctl.core.assignment.solve import solve_job
from cellctl.core.model import JobQualityState


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_every_plan_is_valid(data: st.DataObject) -> None:
    cell = data.draw(small_cells(max_tasks=12))
    state = data.draw(states(cell))
    plan = solve_job(cell, "J", state, time_limit_s=data.draw(st.sampled_from([0.2, 2.0])))
    if plan.status == "infeasible":
        assert plan.reason and not plan.levels
        return
    assert plan.ok, plan.reason
    assert_valid(cell, plan, state)
    assert plan.gap is not None and plan.gap >= 0
    if plan.status == "optimal":
        assert plan.gap <= 1e-4


def test_deadline_returns_best_plan_with_gap() -> None:
    """A 40-task job at a 0.3 s deadline: a valid plan with its gap reported. (CBC alone cannot
    close it that fast; since issue 25 the exact search and the bounds often prove it, gap 0,
    so the status may be either — a feasible plan's gap is still a number.)"""
    from cellctl.core.randomjobs import random_cell
    cell = random_cell(40, 1)
    job = next(iter(cell.jobs))
    plan = solve_job(cell, job, time_limit_s=0.3)
    assert plan.status in ("feasible", "optimal")
    assert plan.gap is not None and 0 <= plan.gap < 0.5
    assert plan.solve_time_s < 3.0
    assert_valid(cell, plan, JobQualityState())
