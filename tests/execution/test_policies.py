"""Every `[scheduler]` policy over random cells, plans and real times (hypothesis).

Invariants for every policy: precedences kept in time, each task done exactly once by an able
agent, one task at a time per agent, the human's order the plan's; with nominal durations no
job longer than its plan's c. Going ahead in both agents' orders ("ahead" + lookahead) never
ends later than plain level-by-level execution of the same plan whatever the real times (a
start is the latest of the agent's previous end and its predecessors' ends; the barrier only
adds terms), checked against the plain run, not against a formula of the code.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import pytest
from exec_cases import EPS, cases
from exec_checks import (
    cases_with_messages,
    check_invariants,
    check_sound_under_messages,
    keeps_human_order,
)
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cellctl.core.model import Cell, Level, Plan, SchedulerConfig
from cellctl.core.scenario import NOMINAL, Scenario
from cellctl.runtime.sim.simulate import fixed_planner, simulate

POLICIES = [SchedulerConfig(p, look) for p in ("paper", "scaled", "ahead", "fill", "off")
            for look in (False, True)]


def _run(cell: Cell, plan: Plan, scenario: Scenario, policy: SchedulerConfig | None
         ) -> dict[str, Any]:
    c = cell if policy is None else replace(cell, scheduler=policy)
    run = simulate(c, scenario, planner=fixed_planner({"J": plan}),
                   reschedule=policy is not None)
    assert run.ok, run.result["shift"].get("fault")
    (job,) = run.result["jobs"]
    return job


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(cases())
def test_every_policy_keeps_the_invariants(case):
    cell, plan, scenario = case
    for policy in POLICIES:
        check_invariants(cell, plan, scenario, _run(cell, plan, scenario, policy),
                         keeps_human_order(policy))


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(cases())
def test_with_nominal_times_no_policy_makes_a_job_longer_than_its_plan(case):
    cell, plan, _ = case
    for policy in POLICIES:
        job = _run(cell, plan, NOMINAL, policy)
        check_invariants(cell, plan, NOMINAL, job, keeps_human_order(policy))
        assert job["makespan"] <= plan.cycle_time + EPS, (policy, job["makespan"])


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(cases(robot_slower=True))
def test_going_ahead_in_both_orders_is_never_later_than_plain(case):
    cell, plan, scenario = case
    plain = _run(cell, plan, scenario, None)
    both = _run(cell, plan, scenario, SchedulerConfig("ahead", True))
    check_invariants(cell, plan, scenario, both)
    assert both["makespan"] <= plain["makespan"] + EPS
    # task by task: nothing starts later than behind the barrier
    start = {e["task"]: e["start"] for e in plain["timeline"]}
    for e in both["timeline"]:
        assert e["start"] <= start[e["task"]] + EPS, e


def test_ahead_alone_goes_only_into_the_window_both_together_drop_the_barrier(small_cell):
    """Hand-worked: A 10 s robot, H1 20 s human (real 12 s) in level 1; R1 8 s robot and B 6 s
    human (after A) in level 2. Plain: level 1 ends at 12, B 12-18, R1 12-20."""
    plan = Plan(job="J", status="optimal", objective=None, cycle_time=26.0,
                levels=(_lv(20.0, ["H1"], ["A"]), _lv(8.0, ["B"], ["R1"])), metrics={},
                solver="hand", solve_time_s=0.0, gap=0.0)
    sc = Scenario(human_durations={"H1": 12.0})
    plain = _run(small_cell, plan, sc, None)
    assert plain["makespan"] == pytest.approx(20.0)
    # the robot alone: at 10 the human has 2 s left, R1 (8 s) would hold B's level: no move
    ahead = _run(small_cell, plan, sc, SchedulerConfig("ahead", False))
    assert ahead["makespan"] == pytest.approx(20.0)
    # both: R1 10-18 on the robot, B 12-18 on the human (A done at 10)
    both = _run(small_cell, plan, sc, SchedulerConfig("ahead", True))
    assert both["makespan"] == pytest.approx(18.0)
    spans = {e["task"]: (e["start"], e["end"]) for e in both["timeline"]}
    assert spans["R1"] == pytest.approx((10.0, 18.0)) and spans["B"] == pytest.approx((12.0, 18.0))


def _lv(c: float, human: list[str], robot: list[str]) -> Level:
    return Level(cycle_time=c, human=tuple(human), robot=tuple(robot))



@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(cases_with_messages(), st.sampled_from(POLICIES))
def test_every_policy_keeps_the_execution_sound_under_messages(case, policy):
    """The message properties (test_properties_messages) under each policy: answered, done
    once by an able agent after its predecessors, the human's untouched order the plan's."""
    cell, plan, scenario = case
    check_sound_under_messages(replace(cell, scheduler=policy), plan, scenario, True)


def test_going_ahead_is_an_action_the_chart_can_log(paper_cell):
    """Paper J1 after the robot's level 1 (T3, T4, T6 done) while the human is on T5: going
    ahead (both agents), the robot takes T1 (after T3, T4) at once, no window needed."""
    from cellctl.core.model import Agent
    from cellctl.core.scheduler.dynamic import ScanInputs, step
    from cellctl.core.scheduler.execution import Assign, Execution, WentAhead, context
    from cellctl.core.scheduler.schedule import from_lists

    ex = Execution(schedule=from_lists([[], ["T9"]], [[], ["T1", "T2"]]), human="T5",
                   finished=frozenset({"T3", "T4", "T6", "T7", "T8"}))
    new, actions = step(ex, context(paper_cell, "J1"), ScanInputs(human_estimate=("T5", 1.0)),
                        policy=SchedulerConfig("fill", True))
    assert WentAhead(Agent.ROBOT, ("T1",), 0, "ahead") in actions
    assert Assign(Agent.ROBOT, "T1", 0) in actions and new.robot == "T1"
    # the paper's policy, same scan: a 1 s window, T1 (12 s) does not fit, nothing moves
    _, paper = step(ex, context(paper_cell, "J1"), ScanInputs(human_estimate=("T5", 1.0)))
    assert not any(isinstance(a, WentAhead | Assign) for a in paper)
