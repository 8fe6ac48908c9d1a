"""The look-ahead guard (policy_guard.py): a robot failure must not find the human gone ahead.

The cell is made for it. Plan: human [H1] then [G]; robot [R0, A] then [B]. H1 24 s (human
only), R0 15 s and B 10 s (robot only), A 10 s either agent, G 20 s (human only); A comes
after R0 and B after A. Nominal: level 1 ends at 25 s (robot), level 2 G 25-45, B 25-35: c = 45 s.

The robot fails A 9.5 s in (at 24.5 s) and homes (5 s); A goes to the human.
- plain: the human waits at the barrier from 24 s, takes A at 24.5 (24.5-34.5); level 2 from
  34.5: G 34.5-54.5, B 34.5-44.5 → 54.5 s.
- going ahead at 24 s (both barriers gone): G 24-44, A 44-54, B waits for A: 54-64 → 64 s,
  longer than plain (the study's random/robot family showed this, up to +10 %).
- with the guard: at 24 s A is in hand, B waits for it and A ends (at nominal) in 1 s, within
  a tenth of G's 20 s, so the human waits: A 24.5-34.5; B 34.5-44.5; G 34.5-54.5 → 54.5 s, as
  plain. A longer wait (A with 5 s left) is not worth a failure that may not come: the human
  goes ahead.
Without B's precedence on A the guard lets the human go ahead: G 24-44, A 44-54, the robot
(homed at 29.5) does B 29.5-39.5 → 54 s, against plain's 54.5.
"""

from __future__ import annotations

import copy
from dataclasses import replace
from typing import Any

import pytest

from cellctl.core.cellfile import parse_cell
from cellctl.core.model import Cell, SchedulerConfig
from cellctl.core.scheduler.execution import Execution, context
from cellctl.core.scheduler.policy_guard import failure_would_wait
from cellctl.core.scheduler.schedule import from_lists
from cellctl.runtime.sim.simulate import fixed_planner, simulate

GUARD_CELL: dict[str, Any] = {
    "cell": {"name": "guard", "scan_period_ms": 10},
    "tasks": {
        "H1": {"robot": {"able": False}, "human": {"time": 24, "cost": 0.4}},
        "R0": {"robot": {"time": 15, "cost": 0.1}, "human": {"able": False}},
        "A": {"robot": {"time": 10, "cost": 0.1}, "human": {"time": 10, "cost": 0.4},
              "after": ["R0"]},
        "G": {"robot": {"able": False}, "human": {"time": 20, "cost": 0.4}},
        "B": {"robot": {"time": 10, "cost": 0.1}, "human": {"able": False}, "after": ["A"]},
    },
    "jobs": {"J": {"tasks": ["H1", "R0", "A", "G", "B"]}},
    "shift": {"jobs": ["J"]},
}
HUMAN = [["H1"], ["G"]]
ROBOT = [["R0", "A"], ["B"]]
FAIL_A = {"events": [{"job": "J", "when": {"on_start": "A"}, "delay": 9.5,
                      "source": "robot", "message": "fail", "task": "A"}]}
DEFAULT = SchedulerConfig("fill", True)


def _cell(b_after_a: bool = True) -> Cell:
    data = copy.deepcopy(GUARD_CELL)
    if not b_after_a:
        del data["tasks"]["B"]["after"]
    return parse_cell(data)


def _job(cell: Cell, plan_of, scenario, policy: SchedulerConfig | None) -> dict[str, Any]:
    c = cell if policy is None else replace(cell, scheduler=policy)
    run = simulate(c, scenario, planner=fixed_planner({"J": plan_of(cell, "J", HUMAN, ROBOT)}),
                   reschedule=policy is not None)
    assert run.ok, run.result["shift"].get("fault")
    (job,) = run.result["jobs"]
    return job


def _span(job: dict[str, Any], task: str, agent: str) -> tuple[float, float]:
    (e,) = [e for e in job["timeline"] if e["task"] == task and e["agent"] == agent
            and e["outcome"] == "done"]
    return e["start"], e["end"]


def test_the_default_is_the_guarded_policy():
    assert parse_cell(copy.deepcopy(GUARD_CELL)).scheduler == DEFAULT


def test_a_failure_the_robot_waits_on_keeps_the_human_behind_the_barrier(plan_of, scenario_of):
    cell = _cell()
    sc = scenario_of(FAIL_A, cell)
    plain = _job(cell, plan_of, sc, None)
    assert plain["makespan"] == pytest.approx(54.5, abs=0.05)
    job = _job(cell, plan_of, sc, DEFAULT)
    assert _span(job, "A", "human") == (pytest.approx(24.5, abs=0.05),
                                        pytest.approx(34.5, abs=0.05))
    assert _span(job, "G", "human")[0] == pytest.approx(34.5, abs=0.05)
    assert _span(job, "B", "robot") == (pytest.approx(34.5, abs=0.05),
                                        pytest.approx(44.5, abs=0.05))
    assert job["makespan"] == pytest.approx(54.5, abs=0.05)


def test_without_a_robot_successor_the_human_still_goes_ahead(plan_of, scenario_of):
    cell = _cell(b_after_a=False)
    sc = scenario_of(FAIL_A, cell)
    assert _job(cell, plan_of, sc, None)["makespan"] == pytest.approx(54.5, abs=0.05)
    job = _job(cell, plan_of, sc, DEFAULT)
    assert _span(job, "G", "human") == (pytest.approx(24.0, abs=0.05),
                                        pytest.approx(44.0, abs=0.05))
    assert _span(job, "A", "human") == (pytest.approx(44.0, abs=0.05),
                                        pytest.approx(54.0, abs=0.05))
    assert job["makespan"] == pytest.approx(54.0, abs=0.05)


def test_the_guard_reads_only_what_the_plain_barrier_would_wait_for():
    """At 24 s (H1 done, A in hand): B waits for A, which ends within a tenth of G's 20 s
    (1 s left): guard. With 5 s left the wait is not worth it; with R0 in hand (5 s left) and
    A after it, A ends in 15 s: no guard either. A robot past its nominal time may end at
    once: it counts as ending now. Once the robot has started B (taken ahead from level 2),
    nothing the human would have waited for behind the barrier is left: no guard."""
    cell = _cell()
    ctx = context(cell, "J")
    ex = Execution(schedule=from_lists([[], ["G"]], [[], ["B"]]), robot="A",
                   finished=frozenset({"H1", "R0"}))
    assert failure_would_wait(ex, ctx, "G", 1, 1.0)
    assert failure_would_wait(ex, ctx, "G", 1, float("inf"))
    assert not failure_would_wait(ex, ctx, "G", 1, 5.0)  # a 5-s wait against G's 20 s
    before = Execution(schedule=from_lists([[], ["G"]], [["A"], ["B"]]), robot="R0",
                       finished=frozenset({"H1"}))
    assert not failure_would_wait(before, ctx, "G", 1, 5.0)  # A would end 15 s from now
    assert not failure_would_wait(before, ctx, "G", 1, 25.0)  # A would start after G's 20 s
    later = Execution(schedule=from_lists([[], ["G"]], [[], []]), level=0, robot="B",
                      finished=frozenset({"H1", "R0", "A"}), ahead_from=(("B", 1),))
    assert not failure_would_wait(later, ctx, "G", 1, 10.0)


def test_under_the_default_orders_the_guard_reads_the_plan_levels():
    """The default's orders (reorder.py) put every task in the current level; the human's G
    came from plan level 2 and the robot's A, in hand with 1 s left, from level 1: taking G
    is going ahead, so the human waits; with 5 s left, or G of A's own level, they do not."""
    from cellctl.core.scheduler import dynamic
    from cellctl.core.scheduler.dynamic import ScanInputs

    cell = _cell()
    ctx = context(cell, "J")
    ex = Execution(schedule=from_lists([["G"]], [["B"]]), robot="A",
                   finished=frozenset({"H1", "R0"}),
                   plan_levels=(("G", 1), ("A", 0), ("B", 1)))
    assert dynamic._held(ex, ctx, ScanInputs(robot_remaining=1.0), True)
    assert not dynamic._held(ex, ctx, ScanInputs(robot_remaining=5.0), True)
    same = replace(ex, plan_levels=(("G", 0), ("A", 0), ("B", 1)))
    assert not dynamic._held(same, ctx, ScanInputs(robot_remaining=1.0), True)
    assert not dynamic._held(replace(ex, plan_levels=()), ctx,
                             ScanInputs(robot_remaining=1.0), True)  # the plan's levels
