"""Both agents' orders by a list schedule at the pace so far (core/scheduler/reorder.py, the
default policy: `fill` with the look-ahead).

Hand-worked, where reordering helps: the human has A then B (10 s each, human only) in the
plan's level 1; the robot's X (20 s, robot only) needs B and waits in level 2. In the plan's
orders, barrier or not, B ends at 20 and X at 40. B first: B 0-10, X 10-30 while the human
does A 10-20 — the job ends at 30 whatever the real times, since A is off every chain.

Where the draws must refuse it: human A then B (10 s each), robot X (9 s, after A) then Z
(12 s, after B). In the plan's orders: A 0-10, B 10-20, X 10-19, Z 20-32 → 32. The longest
chain first has the human do B first (B+Z = 22 against A+X = 19): B 0-10, A 10-20, the robot
Z 10-22, X 22-31 → 31, earlier at nominal. But that ends at B+Z+X against A+B+Z: earlier
only while X is shorter than A (9 s against 10), which real times often reverse; so the
orders stay.
"""

from __future__ import annotations

from dataclasses import replace

import pytest

from cellctl.core.cellfile import parse_cell
from cellctl.core.model import Agent, SchedulerConfig
from cellctl.core.scenario import Scenario
from cellctl.core.scheduler.critical import DRAWS, estimated_end
from cellctl.core.scheduler.dynamic import ScanInputs, step
from cellctl.core.scheduler.execution import Assign, Context, Execution
from cellctl.core.scheduler.reorder import list_orders, reorder, with_orders
from cellctl.core.scheduler.schedule import from_lists
from cellctl.runtime.sim.simulate import fixed_planner, simulate

HELPS = Context(job="J", tasks=frozenset({"A", "B", "X"}), preds={"X": frozenset({"B"})},
                human_time={"A": 10.0, "B": 10.0}, robot_time={"X": 20.0})
HELPS_EX = Execution(schedule=from_lists([["A", "B"], []], [[], ["X"]]))

RISKY = Context(job="J", tasks=frozenset({"A", "B", "X", "Z"}),
                preds={"X": frozenset({"A"}), "Z": frozenset({"B"})},
                human_time={"A": 10.0, "B": 10.0}, robot_time={"X": 9.0, "Z": 12.0})
RISKY_EX = Execution(schedule=from_lists([["A", "B"], []], [[], ["X", "Z"]]))


def test_the_task_the_robot_waits_for_goes_first():
    assert estimated_end(HELPS_EX, HELPS, HELPS_EX.schedule, 1.0, 0.0) == 40.0
    new = reorder(HELPS_EX, HELPS, 1.0, 0.0, 0.0)
    assert new.schedule.level(Agent.HUMAN, 0) == ("B", "A")
    assert new.schedule.level(Agent.ROBOT, 0) == ("X",)
    assert estimated_end(new, HELPS, new.schedule, 1.0, 0.0) == 30.0
    # a slower human (1.5x): still B first, X 15-35, A 15-30
    slow = reorder(HELPS_EX, HELPS, 1.5, 0.0, 0.0)
    assert slow.schedule.level(Agent.HUMAN, 0) == ("B", "A")


def test_the_scan_starts_it_and_only_the_default_reorders():
    new, actions = step(HELPS_EX, HELPS, ScanInputs(), policy=SchedulerConfig("fill", True))
    assert Assign(Agent.HUMAN, "B", 0) in actions and new.human == "B"
    for policy in (SchedulerConfig("paper", False), SchedulerConfig("fill", False),
                   SchedulerConfig("ahead", True)):
        new, _ = step(HELPS_EX, HELPS, ScanInputs(), policy=policy)
        assert new.human == "A", policy


def test_a_change_only_the_nominal_times_favour_is_refused():
    alt = with_orders(RISKY_EX, *list_orders(RISKY_EX, RISKY, 1.0, 0.0, 0.0,
                                             {"A": 19.0, "B": 22.0, "X": 9.0, "Z": 12.0}))
    assert alt.level(Agent.HUMAN, 0) == ("B", "A") and alt.level(Agent.ROBOT, 0) == ("Z", "X")
    keep = [estimated_end(RISKY_EX, RISKY, RISKY_EX.schedule, 1.0, 0.0, k)
            for k in range(DRAWS)]
    ends = [estimated_end(RISKY_EX, RISKY, alt, 1.0, 0.0, k) for k in range(DRAWS)]
    assert (keep[0], ends[0]) == (32.0, 31.0)  # earlier at nominal …
    assert any(e > k for e, k in zip(ends, keep, strict=True))  # … later on some draw
    assert reorder(RISKY_EX, RISKY, 1.0, 0.0, 0.0) is RISKY_EX


CELL = {
    "cell": {"name": "reorder", "scan_period_ms": 10},
    "tasks": {
        "A": {"robot": {"able": False}, "human": {"time": 10, "cost": 0.4}},
        "B": {"robot": {"able": False}, "human": {"time": 10, "cost": 0.4}},
        "X": {"robot": {"time": 20, "cost": 0.1}, "human": {"able": False}, "after": ["B"]},
    },
    "jobs": {"J": {"tasks": ["A", "B", "X"]}},
    "shift": {"jobs": ["J"]},
}


@pytest.mark.parametrize("policy, makespan", [(SchedulerConfig("fill", True), 30.0),
                                              (SchedulerConfig("ahead", True), 40.0),
                                              (None, 40.0)])
def test_a_simulated_job_ends_when_the_hand_worked_orders_say(plan_of, policy, makespan):
    cell = parse_cell(CELL)
    c = cell if policy is None else replace(cell, scheduler=policy)
    run = simulate(c, planner=fixed_planner({"J": plan_of(cell, "J", [["A", "B"], []],
                                                          [[], ["X"]])}),
                   reschedule=policy is not None)
    assert run.ok
    (job,) = run.result["jobs"]
    assert job["makespan"] == pytest.approx(makespan, abs=0.05)
    if policy == SchedulerConfig("fill", True):  # the display showed B first
        first = min((e for e in job["timeline"] if e["agent"] == "human"),
                    key=lambda e: e["start"])
        assert first["task"] == "B"


def test_a_job_with_more_tasks_left_than_the_cap_keeps_its_orders():
    """The reorder runs on the scan thread and its cost grows with the square of the tasks
    left: above `REORDER_MAX_TASKS` the orders stay as the rules make them. The helping case
    above, with robot-only fillers after X, starts A as the plan says; with the fillers cut
    to the cap it starts B again."""
    from cellctl.core.scheduler.dynamic import REORDER_MAX_TASKS

    def padded(n: int) -> tuple[Context, Execution]:
        fill = [f"F{k}" for k in range(n)]
        ctx = replace(HELPS, tasks=HELPS.tasks | set(fill),
                      robot_time=HELPS.robot_time | {f: 1.0 for f in fill})
        return ctx, Execution(schedule=from_lists([["A", "B"], []], [[], ["X", *fill]]))

    policy = SchedulerConfig("fill", True)
    ctx, ex = padded(REORDER_MAX_TASKS - 3 + 1)  # one task over the cap
    new, _ = step(ex, ctx, ScanInputs(), policy=policy)
    assert new.human == "A"
    ctx, ex = padded(REORDER_MAX_TASKS - 3)  # at the cap
    new, _ = step(ex, ctx, ScanInputs(), policy=policy)
    assert new.human == "B"


def test_a_slower_robot_is_estimated_at_its_pace():
    """The human has H in hand (5 s left), then K (20 s); the robot's W (10 s) waits for H, its
    L (10 s) for nothing. At nominal both orders end at 25 s (K; W 5-15, L 15-25), so the
    robot keeps W first and waits. At twice its nominal times (its pace so far in the job) W
    first ends at 5 + 20 + 20 = 45, L first at 20 + 20 = 40: the robot starts L. At 1.01, W
    first would end at 25.2 and L first at 25 — but 1 % is the scan's grid, not a slower robot:
    the order stays."""
    ctx = Context(job="J", tasks=frozenset({"H", "K", "W", "L"}), preds={"W": frozenset({"H"})},
                  human_time={"H": 20.0, "K": 20.0}, robot_time={"W": 10.0, "L": 10.0})
    ex = Execution(schedule=from_lists([["K"]], [["W", "L"]]), human="H")
    policy = SchedulerConfig("fill", True)
    for pace, robot in ((1.0, None), (1.01, None), (2.0, "L")):
        new, actions = step(ex, ctx, ScanInputs(human_estimate=("H", 5.0), robot_pace=pace),
                            policy=policy)
        assert new.robot == robot, pace
        assert (Assign(Agent.ROBOT, "L", 0) in actions) is (robot == "L")


PACE_CELL = {
    "cell": {"name": "robot-pace", "scan_period_ms": 10},
    "tasks": {
        "R0": {"robot": {"time": 5, "cost": 0.1}, "human": {"able": False}},
        "H": {"robot": {"able": False}, "human": {"time": 14, "cost": 0.4}},
        "K": {"robot": {"able": False}, "human": {"time": 30, "cost": 0.4}},
        "W": {"robot": {"time": 10, "cost": 0.1}, "human": {"able": False}, "after": ["H"]},
        "L": {"robot": {"time": 10, "cost": 0.1}, "human": {"able": False}},
    },
    "jobs": {"J": {"tasks": ["R0", "H", "K", "W", "L"]}},
    "shift": {"jobs": ["J"]},
}


@pytest.mark.parametrize("factor, makespan", [(1.0, 44.0), (2.0, 50.0)])
def test_the_robot_pace_is_learnt_from_its_done_tasks(plan_of, factor, makespan):
    """The plan: the human H (14 s) then K (30 s); the robot R0, W (after H), L. At nominal
    robot times R0 ends at 5 and the robot waits for H: W 14-24, L 24-34, K ends the job at 44
    whichever goes first. At twice nominal R0 ends at 10 (pace 2): W first would end at
    14 + 20 + 20 = 54, L first L 10-30, W 30-50: the job ends at 50."""
    cell = parse_cell(PACE_CELL)
    sc = Scenario(seed=0, human_durations={"H": 14.0, "K": 30.0},
                  robot_durations={t: factor * cell.tasks[t].time(Agent.ROBOT)
                                   for t in ("R0", "W", "L")})
    run = simulate(cell, sc, planner=fixed_planner({"J": plan_of(cell, "J", [["H", "K"]],
                                                                 [["R0", "W", "L"]])}))
    assert run.ok
    (job,) = run.result["jobs"]
    assert job["makespan"] == pytest.approx(makespan, abs=0.1)
    robot = [e["task"] for e in sorted(job["timeline"], key=lambda e: e["start"])
             if e["agent"] == "robot"]
    assert robot == (["R0", "W", "L"] if factor == 1.0 else ["R0", "L", "W"])
