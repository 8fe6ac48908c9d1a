"""Properties of the executed shift over random cells, plans and scenarios (hypothesis).

The cells, plans and scenarios come from exec_cases.cases.
"""

from __future__ import annotations

from typing import Any

from exec_cases import EPS, cases, robot_overrun_cases
from exec_checks import check_invariants, keeps_human_order
from hypothesis import HealthCheck, given, settings

from cellctl.core.model import Agent, Cell, Plan
from cellctl.core.scenario import Scenario
from cellctl.runtime.sim.simulate import fixed_planner, simulate


def _run(cell: Cell, plan: Plan, scenario: Scenario, reschedule: bool) -> dict[str, Any]:
    run = simulate(cell, scenario, planner=fixed_planner({"J": plan}), reschedule=reschedule)
    assert run.ok, run.result["shift"].get("fault")
    (job,) = run.result["jobs"]
    return job


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(cases())
def test_execution_invariants_and_the_level_barrier(case):
    cell, plan, scenario = case
    for reschedule in (True, False):
        job = _run(cell, plan, scenario, reschedule)
        check_invariants(cell, plan, scenario, job, keeps_human_order(cell.scheduler, reschedule))
        if reschedule:
            continue
        level_of = {t: i for i, lv in enumerate(plan.levels) for t in lv.human + lv.robot}
        tl = job["timeline"]
        for i in range(1, len(plan.levels)):  # no task of level i before level i-1 is over
            prev_end = max(e["end"] for e in tl if level_of[e["task"]] == i - 1)
            start = min(e["start"] for e in tl if level_of[e["task"]] == i)
            assert prev_end <= start + EPS
        assert all(e["level"] == level_of[e["task"]] + 1 for e in tl)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(cases(slower_only=True))
def test_rescheduling_is_never_slower_nor_idler_when_the_human_is_slow(case):
    cell, plan, scenario = case
    with_r = _run(cell, plan, scenario, True)
    without = _run(cell, plan, scenario, False)
    keep = keeps_human_order(cell.scheduler)
    check_invariants(cell, plan, scenario, with_r, keep)
    assert with_r["makespan"] <= without["makespan"] + EPS
    assert with_r["idle"]["robot"] <= without["idle"]["robot"] + EPS
    # the human's work is the same in both runs (in the same order unless the policy says)
    human = [e["task"] for e in with_r["timeline"] if e["agent"] == "human"]
    plain = [e["task"] for e in without["timeline"] if e["agent"] == "human"]
    assert human == plain if keep else sorted(human) == sorted(plain)


def _moved_slow(cell: Cell, plan: Plan, scenario: Scenario, job: dict[str, Any]) -> list[str]:
    """Robot tasks slower than nominal that ran outside their planned level (moved)."""
    level_of = {t: i + 1 for i, lv in enumerate(plan.levels) for t in lv.robot}
    return [e["task"] for e in job["timeline"] if e["agent"] == "robot"
            and e["level"] != level_of.get(e["task"])
            and scenario.duration(cell, e["task"], Agent.ROBOT)
            > cell.tasks[e["task"]].time(Agent.ROBOT) + EPS]


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(cases(slower_only=True, robot_slower=True))
def test_rescheduling_is_never_slower_when_the_robot_is_slow_too(case):
    """The robot over its nominal time says nothing of when it will be free: no window then,
    and moves not started yet go back, so a slow robot task in hand never costs a level."""
    cell, plan, scenario = case
    with_r = _run(cell, plan, scenario, True)
    without = _run(cell, plan, scenario, False)
    check_invariants(cell, plan, scenario, with_r, keeps_human_order(cell.scheduler))
    slow_moved = _moved_slow(cell, plan, scenario, with_r)
    if not slow_moved:
        assert with_r["makespan"] <= without["makespan"] + EPS, (with_r, without)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(robot_overrun_cases())
def test_rescheduling_is_never_slower_when_the_robot_overruns_its_task_in_hand(case):
    cell, plan, scenario = case
    with_r = _run(cell, plan, scenario, True)
    without = _run(cell, plan, scenario, False)
    check_invariants(cell, plan, scenario, with_r, keeps_human_order(cell.scheduler))
    assert with_r["makespan"] <= without["makespan"] + EPS, (with_r, without)
