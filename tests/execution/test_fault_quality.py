"""A job that ends in fault: its job quality and the shift's from the work done up to the fault.

updateJQ (DESIGN §3.2) over the real durations: with the paper's weight metric (average,
sum t*k over c), the human's T5 (load 9) from 0 to 10 s weighs 10 * 9 = 90 s*kg, whatever the
fault; the job's c is its real length up to the fault (its makespan).
"""

from __future__ import annotations

import pytest

from cellctl.runtime.sim.simulate import fixed_planner, simulate

ESTOP_AT_3 = {"events": [{"job": "J1", "when": {"at": 3.0}, "source": "robot",
                          "message": "emergency_stop"}]}


def test_an_emergency_stop_that_never_clears_keeps_the_real_work(paper_cell, plan_of,
                                                                 scenario_of):
    plan = plan_of(paper_cell, "J1", [["T5", "T7", "T8"], ["T9"]],
                   [["T3", "T4", "T6"], ["T1", "T2"]])
    run = simulate(paper_cell, scenario_of(ESTOP_AT_3), planner=fixed_planner({"J1": plan}))
    assert not run.ok
    (j1,) = run.result["jobs"]
    assert "fault" in j1
    t5 = [e for e in j1["timeline"] if e["task"] == "T5"]
    assert [(e["start"], e["end"], e["outcome"]) for e in t5] == [(0.0, 10.0, "done")]
    c = j1["makespan"]
    assert c >= 10.0
    # K_av = (t_e * K0 + 10 * 9) / (t_m + c) with an empty shift state (K0 = t_e = t_m = 0)
    assert j1["metrics"]["weight"] == pytest.approx(90.0 / c, abs=1e-6)
    assert run.result["shift"]["metrics"]["weight"] == pytest.approx(90.0 / c, abs=1e-6)


def test_a_fault_in_the_second_job_folds_both_jobs_into_the_shift(paper_cell, plan_of,
                                                                   scenario_of):
    """J1 nominal with the paper's plan (T5 50-60 s, c = 85 s: level 1 60 s, level 2 25 s);
    J2 with T5 first for the human, stopped at 3 s for good: T5 again, 0-10 s."""
    j1 = plan_of(paper_cell, "J1", [["T7", "T8", "T5"], ["T9"]],
                 [["T3", "T4", "T6"], ["T1", "T2"]])
    j2 = plan_of(paper_cell, "J2", [["T5", "T3"]], [["T4", "T6", "T1", "T2"]])
    sc = scenario_of({"events": [{**ESTOP_AT_3["events"][0], "job": "J2"}]})
    run = simulate(paper_cell, sc, planner=fixed_planner({"J1": j1, "J2": j2}))
    first, second = run.result["jobs"]
    assert first["makespan"] == pytest.approx(85.0) and "fault" not in first
    assert first["metrics"]["weight"] == pytest.approx(90.0 / 85.0, abs=1e-6)
    c2 = second["makespan"]
    want = (90.0 + 90.0) / (85.0 + c2)
    assert second["metrics"]["weight"] == pytest.approx(want, abs=1e-6)
    assert run.result["shift"]["metrics"]["weight"] == pytest.approx(want, abs=1e-6)
