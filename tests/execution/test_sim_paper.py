"""The paper's experiments on the virtual-time simulated cell (Sec. VIII), worked by hand.

J1 with the paper's plan S_H = {[T7,T8,T5],[T9]}, S_R = {[T3,T4,T6],[T1,T2]} and T5 lasting
15 s: the human's work is 25 + 25 + 15 + 25 = 90 s in a row, the robot's 12+12+25+12+12 = 73 s.
"""

from __future__ import annotations

import pytest

from cellctl.core.jobquality import HumanWork, update_state
from cellctl.core.model import JobQualityState, MetricState
from cellctl.runtime.sim.simulate import fixed_planner, milp_planner, simulate


def _entries(job, task=None, agent=None):
    return [e for e in job["timeline"]
            if (task is None or e["task"] == task) and (agent is None or e["agent"] == agent)]


@pytest.fixture(scope="module")
def paper_j2(paper_cell, plan_of):
    return plan_of(paper_cell, "J2", [["T3"], ["T1", "T2"]], [["T4"], ["T5", "T6"]])


def _run(cell, scenario, j1, j2, reschedule):
    return simulate(cell, scenario, planner=fixed_planner({"J1": j1, "J2": j2}),
                    reschedule=reschedule)


def test_t5_slow_with_rescheduling_t1_joins_level_1(paper_cell, paper_j1, paper_j2,
                                                    scenario_of):
    run = _run(paper_cell, scenario_of({"human": {"durations": {"T5": 15.0}}}), paper_j1,
               paper_j2, True)
    j1 = run.result["jobs"][0]
    (t1,) = _entries(j1, "T1")
    # T5 starts at 50 s; the rate estimate 15 - e exceeds 12 s once progress passes 5 %
    # (e >= 0.75 s) and until e = 3 s: T1 starts in that interval, in level 1.
    assert t1["agent"] == "robot" and t1["level"] == 1
    assert 50.75 - 1e-9 <= t1["start"] < 53.0 and t1["end"] == pytest.approx(t1["start"] + 12)
    (t2,) = _entries(j1, "T2")
    assert t2["level"] == 2 and t2["start"] == pytest.approx(65.0)
    assert j1["makespan"] == pytest.approx(90.0)
    assert j1["idle"]["robot"] == pytest.approx(90.0 - 73.0)
    assert j1["idle"]["human"] == pytest.approx(0.0)
    assert [m.moved.tasks for m in run.reschedules if m.moved.level == 0] == [("T1",)]


def test_t5_slow_without_rescheduling_keeps_the_level_barrier(paper_cell, paper_j1, paper_j2,
                                                             scenario_of):
    run = _run(paper_cell, scenario_of({"human": {"durations": {"T5": 15.0}}}), paper_j1,
               paper_j2, False)
    j1 = run.result["jobs"][0]
    assert run.reschedules == []
    (t1,) = _entries(j1, "T1")
    (t2,) = _entries(j1, "T2")
    assert (t1["level"], t1["start"], t1["end"]) == (2, pytest.approx(65.0), pytest.approx(77))
    assert (t2["start"], t2["end"]) == (pytest.approx(77.0), pytest.approx(89.0))
    assert j1["makespan"] == pytest.approx(90.0)
    assert j1["idle"]["robot"] == pytest.approx(17.0)


def test_nominal_j1_follows_the_plan_exactly(paper_cell, paper_j1, paper_j2):
    from cellctl.core.scenario import NOMINAL

    run = _run(paper_cell, NOMINAL, paper_j1, paper_j2, True)
    j1 = run.result["jobs"][0]
    assert j1["makespan"] == pytest.approx(85.0)  # the plan's c
    assert [e["task"] for e in _entries(j1, agent="human")] == ["T7", "T8", "T5", "T9"]
    assert [e["task"] for e in _entries(j1, agent="robot")] == ["T3", "T4", "T6", "T1", "T2"]
    # K_av = 10 * 9 / 85
    assert j1["metrics"]["weight"] == pytest.approx(90 / 85, abs=1e-6)


def test_j2_is_planned_from_j1s_real_metric(paper_cell, paper_j1, paper_j2, scenario_of):
    run = _run(paper_cell, scenario_of({"human": {"durations": {"T5": 15.0}}}), paper_j1,
               paper_j2, True)
    (j1_name, s1), (j2_name, s2) = run.plans_state
    assert (j1_name, j2_name) == ("J1", "J2")
    assert s1.get("weight") == MetricState()
    # real T5 = 15 s, real c = 90 s: K0 = 15 * 9 / 90 = 1.5, t_e = t_m = 90.
    w = s2.get("weight")
    assert w.k0 == pytest.approx(1.5) and w.t_e == pytest.approx(90) and w.t_m == w.t_e
    assert run.result["jobs"][0]["metrics"]["weight"] == pytest.approx(1.5)
    # J2 (paper plan: the human does T3, T1, T2, no weight): K = 90 * 1.5 / (90 + c2)
    j2 = run.result["jobs"][1]
    assert j2["metrics"]["weight"] == pytest.approx(135 / (90 + j2["makespan"]), abs=1e-6)
    assert run.result["shift"]["makespan"] == pytest.approx(90 + j2["makespan"])


def test_update_jq_with_the_papers_numbers(paper_cell):
    """Paper: after J1 with real t_H5 = 15 s and c = 79 s, K_1,av = 15 * 9 / 79 = 1.71."""
    work = [HumanWork("T7", 25), HumanWork("T8", 25), HumanWork("T5", 15), HumanWork("T9", 14)]
    state = update_state(paper_cell, JobQualityState(), work, 79.0)
    w = state.get("weight")
    assert w.k0 == pytest.approx(1.7089, abs=1e-4)
    assert round(w.k0, 2) == 1.71
    assert w.t_e == 79.0 and w.t_m == 79.0


def test_paper_shift_with_c_79_plans_j2_from_k0_1_71(paper_cell, paper_j1, scenario_of):
    """A J1 that really lasts 79 s (as in the paper): T7 = T8 = 24 s, T5 = 15 s, T9 = 16 s.

    T5 starts at 48 s; at 49 s the robot is idle and the rate estimate (15 - 1 = 14 s) lets T1
    in: 49-61 s. Level 1 ends at 63 s, T9 at 79 s, the robot's T2 63-75 s. So c = 79 and
    K0 = 15 * 9 / 79 = 1.709 for J2, whose MILP plan (DESIGN §3.1) gives the human neither
    weight task.
    """
    sc = scenario_of({"human": {"durations": {"T7": 24.0, "T8": 24.0, "T5": 15.0,
                                              "T9": 16.0}}})
    run = simulate(paper_cell, sc, planner=fixed_planner({"J1": paper_j1}, then=milp_planner))
    j1, j2 = run.result["jobs"]
    (t1,) = _entries(j1, "T1")
    assert t1["level"] == 1 and t1["start"] == pytest.approx(49.0)
    assert j1["makespan"] == pytest.approx(79.0)
    assert j1["metrics"]["weight"] == pytest.approx(135 / 79, abs=1e-6)
    _, s2 = run.plans_state[1]
    assert s2.get("weight").k0 == pytest.approx(1.709, abs=1e-3)
    human = {t for lv in j2["plan"]["levels"] for t in lv["human"]}
    assert j2["plan"]["status"] == "optimal"
    assert not human & {"T5", "T6"}
    assert j2["plan"]["cycle_time"] == pytest.approx(65.0)


def test_the_papers_given_j1_plan_scores_as_the_milp_optimum(paper_cell):
    """DESIGN §3.1: the paper's S_H={[7,8,5],[9]}, S_R={[3,4,6],[1,2]} is one of the optima:
    objective 6.3 and c = 85 s; its weight metric 10 * 9 / 85 is under the 1.1 bound."""
    from cellctl.core.scheduler.given import given_plan

    plan = given_plan(paper_cell, "J1", [["T7", "T8", "T5"], ["T9"]],
                      [["T3", "T4", "T6"], ["T1", "T2"]], JobQualityState())
    assert plan.objective == pytest.approx(6.3)
    assert plan.cycle_time == pytest.approx(85.0)
    assert [lv.cycle_time for lv in plan.levels] == [60.0, 25.0]
    w = plan.metrics["weight"]
    assert w.value == pytest.approx(90 / 85) and w.value <= w.bound == 1.1


def test_a_scenarios_plan_runs_instead_of_the_milps(paper_cell, examples):
    """t5_slow.toml pins the paper's J1 plan; J2 is then the MILP's, from J1's real metric."""
    from cellctl.core.scenario import load_scenario

    sc = load_scenario(examples / "scenarios" / "t5_slow.toml", paper_cell)
    run = simulate(paper_cell, sc)
    j1, j2 = run.result["jobs"]
    assert j1["plan"]["solver"] == "scenario"
    assert [lv["human"] for lv in j1["plan"]["levels"]] == [["T7", "T8", "T5"], ["T9"]]
    (t1,) = _entries(j1, "T1")
    assert t1["level"] == 1  # moved into level 1 while the human is on the slow T5
    assert j2["plan"]["solver"] != "scenario"
    assert run.plans_state[1][1].get("weight").k0 == pytest.approx(135 / j1["makespan"])
