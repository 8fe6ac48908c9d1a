"""The robot's critical task first (core/scheduler/critical.py, `fill` with the look-ahead).

Hand-worked on the shape the study found (random/robot): the robot, free after homing, has
T12 (13 s), T4 (41 s) and T10 (8 s) in its order; the human has T14 in hand (27 s left) and
then T11 (18 s), which needs T10. In the robot's order T11 starts at 62 and the job ends at
80; T10 first lets the human start T11 at 27, and the robot's own work (62 s) ends the job.
T4 first (the longest task) ends at 80 too, so it is not taken.
"""

from __future__ import annotations

from dataclasses import replace

from cellctl.core.model import Agent, SchedulerConfig
from cellctl.core.scheduler.critical import critical_first, estimated_end
from cellctl.core.scheduler.dynamic import ScanInputs, step
from cellctl.core.scheduler.execution import Assign, Context, Execution, WentAhead
from cellctl.core.scheduler.schedule import from_lists

CTX = Context(job="J", tasks=frozenset({"T4", "T10", "T11", "T12", "T14"}),
              preds={"T11": frozenset({"T10"}), "T10": frozenset({"T9"})},
              human_time={"T14": 27.0, "T11": 18.0},
              robot_time={"T4": 41.0, "T10": 8.0, "T12": 13.0})
EX = Execution(schedule=from_lists([[], [], [], ["T11"]], [["T12"], ["T4"], ["T10"], []]),
               human="T14", finished=frozenset({"T9"}))


def test_estimated_end_by_hand():
    assert estimated_end(EX, CTX, EX.schedule, 1.0, 27.0) == 80.0
    moved = from_lists([[], [], [], ["T11"]], [["T10", "T12"], ["T4"], [], []])
    assert estimated_end(EX, CTX, moved, 1.0, 27.0) == 62.0
    # a human at 1.5x nominal: T11 27 s, from 27 to 54, still before the robot's 62
    assert estimated_end(EX, CTX, moved, 1.5, 27.0) == 62.0


def test_the_task_that_frees_the_human_goes_first():
    new = critical_first(EX, CTX, 1.0, 27.0)
    assert new.schedule.level(Agent.ROBOT, 0) == ("T10", "T12")
    assert new.schedule.level(Agent.ROBOT, 2) == ()
    assert new.schedule.human == EX.schedule.human  # the human's order is untouched


def test_nothing_moves_when_no_order_ends_earlier():
    # T11 does not need T10: every robot order ends at 62, the plan's order is kept
    ctx = Context(job="J", tasks=CTX.tasks, preds={}, human_time=CTX.human_time,
                  robot_time=CTX.robot_time)
    assert critical_first(EX, ctx, 1.0, 27.0) is EX
    # the robot holding a task: nothing is decided
    busy = Execution(schedule=EX.schedule, human="T14", robot="T12", finished=EX.finished)
    assert critical_first(busy, CTX, 1.0, 27.0) is busy


def test_a_task_waiting_for_the_robots_own_work_is_not_first():
    # T10 now needs T4 (the robot's): it cannot go before it
    ctx = Context(job="J", tasks=CTX.tasks, preds={"T11": frozenset({"T10"}),
                                                   "T10": frozenset({"T4"})},
                  human_time=CTX.human_time, robot_time=CTX.robot_time)
    new = critical_first(EX, ctx, 1.0, 27.0)
    assert new.schedule.level(Agent.ROBOT, 0)[0] != "T10"


def test_the_scan_reports_the_move_and_starts_it():
    # the default policy's scan: its orders (reorder.py) look first and find the same move
    new, actions = step(EX, CTX, ScanInputs(human_estimate=("T14", 27.0)),
                        policy=SchedulerConfig("fill", True))
    assert any(isinstance(a, WentAhead) and a.agent is Agent.ROBOT and a.tasks[0] == "T10"
               for a in actions)
    assert Assign(Agent.ROBOT, "T10", 0) in actions and new.robot == "T10"
    # the paper's policy and `fill` without the look-ahead keep the plan's order
    for policy in (SchedulerConfig("paper", False), SchedulerConfig("fill", False)):
        new, _ = step(EX, CTX, ScanInputs(human_estimate=("T14", 27.0)), policy=policy)
        assert new.robot == "T12"


def test_a_decision_is_taken_again_only_when_the_state_changes():
    from cellctl.core.scheduler import dynamic

    # T11 without predecessors: no order is better; the scan remembers that it looked
    ctx = Context(job="J", tasks=CTX.tasks, preds={}, human_time=CTX.human_time,
                  robot_time=CTX.robot_time)
    inp = ScanInputs(human_estimate=("T14", 27.0))
    looked = dynamic._critical(EX, ctx, inp, [])
    assert looked.schedule == EX.schedule and looked.decided
    assert dynamic._critical(looked, ctx, inp, []) is looked  # same state: not again
    # with T10 in T11's chain the same state is not looked at again either …
    assert dynamic._critical(looked, CTX, inp, []) is looked
    # … until a task ends (T13, say): decided again, and T10 goes first
    ended = replace(looked, finished=looked.finished | {"T13"})
    moved = dynamic._critical(ended, CTX, inp, acts := [])
    assert moved.schedule.level(Agent.ROBOT, 0)[0] == "T10"
    assert acts == [WentAhead(Agent.ROBOT, ("T10",), 0, "critical")]
