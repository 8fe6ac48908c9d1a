"""What the deadline and the solver choice give back (no timing asserted: the machine varies)."""

from __future__ import annotations

import pytest
from plan_checks import assert_valid

from cellctl.core.assignment.formulation import SolverUnavailable, new_model
from cellctl.core.assignment.solve import solve_job
from cellctl.core.model import JobQualityState
from cellctl.core.randomjobs import random_cell


@pytest.mark.parametrize("limit", [0.0, 0.01, 0.05])
def test_a_deadline_shorter_than_the_model_build_still_gives_a_valid_plan(limit: float) -> None:
    """Too little time for the MILP: the starting plan comes back, with a gap against a bound."""
    cell = random_cell(40, 1)
    job = next(iter(cell.jobs))
    plan = solve_job(cell, job, time_limit_s=limit)
    assert plan.status == "feasible", plan.reason
    assert plan.gap is not None and 0 <= plan.gap < 1
    assert_valid(cell, plan, JobQualityState())


def test_an_unavailable_solver_says_so_in_one_clean_line() -> None:
    try:
        new_model("gurobi")
    except SolverUnavailable as e:
        msg = str(e)
    else:
        pytest.skip("Gurobi is installed here")
    assert "\n" not in msg and "gurobi" in msg and "not available" in msg
    assert "Plase" not in msg and not msg.endswith("the)")
