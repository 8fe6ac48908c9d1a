"""Reschedule when the robot is slow, and moves reconsidered until the robot starts them.

The cell is the paper's plus T10 (robot only, 8 s, after T3), the reviewer's; J1 runs with the
paper's plan and T10 in level 2: S_H = {[T7,T8,T5],[T9]}, S_R = {[T3,T4,T6],[T1,T2,T10]}.
Human level 1: T7 0-25, T8 25-50, T5 50-60 (nominal); robot: T3 0-12, T4 12-24, T6 from 24.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import replace

import pytest

from cellctl.core.cellfile import parse_cell
from cellctl.core.model import Agent, SchedulerConfig
from cellctl.core.scheduler.dynamic import ScanInputs, step
from cellctl.core.scheduler.execution import Execution, Rescheduled, context
from cellctl.core.scheduler.reschedule import robot_remaining
from cellctl.core.scheduler.schedule import from_lists
from cellctl.runtime.sim.simulate import fixed_planner, simulate

T10 = {"robot": {"cost": 0.1, "time": 8, "program": 10}, "human": {"able": False},
       "after": ["T3"]}


@pytest.fixture(scope="module")
def t10_cell(examples):
    data = tomllib.loads((examples / "paper_cell.toml").read_text())
    data["tasks"]["T10"] = T10
    data["jobs"]["J1"]["tasks"] = [*data["jobs"]["J1"]["tasks"], "T10"]
    data["shift"]["jobs"] = ["J1"]
    return parse_cell(data)


@pytest.fixture(scope="module")
def t10_plan(t10_cell, plan_of):
    return plan_of(t10_cell, "J1", [["T7", "T8", "T5"], ["T9"]],
                   [["T3", "T4", "T6"], ["T1", "T2", "T10"]])


def _job(cell, plan, scenario, reschedule):
    run = simulate(cell, scenario, planner=fixed_planner({"J1": plan}), reschedule=reschedule)
    (job,) = run.result["jobs"]
    return run, job


def _entry(job, task):
    (e,) = [e for e in job["timeline"] if e["task"] == task and e["outcome"] == "done"]
    return e


def test_the_robots_remaining_time_is_unknown_once_it_overruns():
    assert robot_remaining(25.0, 10.0) == 15.0
    assert robot_remaining(25.0, 25.0) == 0.0
    assert robot_remaining(25.0, 25.5) == math.inf  # past nominal, no done: no estimate
    assert robot_remaining(25.0, 3.0, stopped=True) == math.inf


def test_t6_slow_t10_pulled_at_24_goes_back_when_t6_overruns(t10_cell, t10_plan, scenario_of):
    """T6 takes 45 s (24-69). At 24 s: t_res = 1 + 25 + 10 = 36, T6 has 25 s left: a window
    of 11 s takes T10 (8 s). At 49 s T6 is past its nominal 25 s: no window, T10 goes back.
    Level 1 ends at 69 (robot); level 2: T9 69-94, T1 69-81, T2 81-93, T10 93-101."""
    sc = scenario_of({"robot": {"durations": {"T6": 45.0}}}, t10_cell)
    run, job = _job(t10_cell, t10_plan, sc, True)
    _, without = _job(t10_cell, t10_plan, sc, False)
    assert without["makespan"] == pytest.approx(101.0)
    assert job["makespan"] == pytest.approx(101.0)  # was 102: T10 ran 69-77 in level 1
    t10 = _entry(job, "T10")
    assert (t10["level"], t10["start"], t10["end"]) == (2, pytest.approx(93.0),
                                                         pytest.approx(101.0))
    pulled, back = run.reschedules
    assert pulled.moved.tasks == ("T10",) and pulled.time == pytest.approx(24.0, abs=0.02)
    assert back.moved.tasks == () and back.moved.returned == ("T10",)
    assert 49.0 <= back.time <= 49.0 + 0.02


def test_t6_times_out_t10_is_not_run_in_level_1_on_a_window_it_cannot_know(
        t10_cell, t10_plan, scenario_of):
    """T6 takes 100 s: the timeout (2 x 25 + 5 = 55 s) aborts it at 79 s and the human does
    it, 79-89 (nominal 10 s), while the robot homes 79-84. At 84 the human has 5 s of T6 left:
    T10 (8 s) does not fit. Level 2 from 89: T9 89-114, T1 89-101, T2 101-113, T10 113-121
    (the handover takes one 10 ms scan)."""
    sc = scenario_of({"robot": {"durations": {"T6": 100.0}}}, t10_cell)
    _, job = _job(t10_cell, t10_plan, sc, True)
    _, without = _job(t10_cell, t10_plan, sc, False)
    assert without["makespan"] == pytest.approx(121.0, abs=0.02)
    assert job["makespan"] == pytest.approx(121.0, abs=0.02)
    assert _entry(job, "T6")["agent"] == "human"
    assert _entry(job, "T10")["start"] == pytest.approx(113.0, abs=0.02)


def test_the_reviewers_timeout_scenario_with_messages_is_not_slower(t10_cell, t10_plan,
                                                                    scenario_of):
    """The reviewer's my2.toml (J1 part): reassign T3, delegate T8, T6 taking 100 s
    (127.02 s with Reschedule vs 117 s without, before)."""
    sc = scenario_of({"seed": 4, "robot": {"durations": {"T6": 100.0}}, "events": [
        {"job": "J1", "when": {"on_start": "T3"}, "delay": 1.0, "source": "human",
         "message": "reassign"},
        {"job": "J1", "when": {"on_start": "T8"}, "delay": 3.0, "source": "human",
         "message": "delegate"}]}, t10_cell)
    _, job = _job(t10_cell, t10_plan, sc, True)
    _, without = _job(t10_cell, t10_plan, sc, False)
    assert job["makespan"] <= without["makespan"] + 1e-6


def test_a_move_not_started_goes_back_when_the_window_closes(paper_cell):
    """Paper J1 at 24 s: T4 done, T6 in hand, human on T7 with 1 s left (t_res 36 s)."""
    ctx = context(paper_cell, "J1")
    ex = Execution(schedule=from_lists([["T8", "T5"], ["T9"]], [[], ["T1", "T2"]]),
                   human="T7", robot="T6", finished=frozenset({"T3", "T4"}))
    est = ScanInputs(human_estimate=("T7", 1.0), robot_ready=False, robot_remaining=20.0)
    ex, actions = step(ex, ctx, est)  # window 36 - 20 = 16: T1 (12 s) fits, T1 + T2 not
    assert [a.tasks for a in actions if isinstance(a, Rescheduled)] == [("T1",)]
    assert ex.schedule.robot == (("T1",), ("T2",))
    same, actions = step(ex, ctx, est)  # the same window: nothing to say
    assert actions == [] and same == ex
    late = ScanInputs(human_estimate=("T7", 1.0), robot_ready=False,
                      robot_remaining=math.inf)
    ex, actions = step(ex, ctx, late)
    (r,) = [a for a in actions if isinstance(a, Rescheduled)]
    assert (r.tasks, r.returned) == ((), ("T1",))
    assert ex.schedule.robot == ((), ("T1", "T2"))  # back in place, the plan's order
    assert ex.pulled == ()


def test_a_started_move_is_final(paper_cell):
    ctx = context(paper_cell, "J1")
    ex = Execution(schedule=from_lists([["T8", "T5"], ["T9"]], [[], ["T1", "T2"]]),
                   human="T7", robot=None, finished=frozenset({"T3", "T4", "T6"}))
    ex, _ = step(ex, ctx, ScanInputs(human_estimate=("T7", 3.0)))  # t_res 38: T1 + T2 fit
    assert ex.robot == "T1" and ex.pulled == ("T2",)
    ex, actions = step(ex, ctx, ScanInputs(human_estimate=("T7", 1.0), robot_ready=False,
                                           robot_remaining=math.inf))
    assert ex.robot == "T1"  # the task in hand stays; only T2 goes back
    assert ex.schedule.robot == ((), ("T2",))


KCELL = {
    "cell": {"name": "knap"},
    "metrics": [{"name": "w", "kind": "summed", "bound": 100}],
    "tasks": {
        "H1": {"robot": {"able": False}, "human": {"cost": 0.1, "time": 25}},
        "H2": {"robot": {"able": False}, "human": {"cost": 0.1, "time": 5}},
        "R0": {"robot": {"cost": 0.1, "time": 5, "program": 1}, "human": {"able": False}},
        "A": {"robot": {"cost": 0.1, "time": 12, "program": 2}, "human": {"cost": 1, "time": 30}},
        "B": {"robot": {"cost": 0.1, "time": 10, "program": 3}, "human": {"cost": 1, "time": 30}},
        "C": {"robot": {"cost": 0.1, "time": 9, "program": 4}, "human": {"cost": 1, "time": 30}},
        "D": {"robot": {"cost": 0.1, "time": 3, "program": 5}, "human": {"able": False},
              "after": ["C"]},
        "E": {"robot": {"cost": 0.1, "time": 4, "program": 6}, "human": {"able": False},
              "after": ["H1"]},
    },
    "jobs": {"J": {"tasks": ["H1", "H2", "R0", "A", "B", "C", "D", "E"]}},
    "shift": {"jobs": ["J"]},
}


def test_early_picks_are_reconsidered_when_the_window_grows(plan_of, scenario_of):
    """The reviewer's kcell/kscen2: H1 takes 32 s (nominal 25). At 0 s the estimate is
    nominal (25 s), window 25 - 5 = 20: B + C (19 s). From 5 % progress (1.6 s) the rate
    estimate is 32 - e and the window 27: A + C + D (24 s) fills it better, and B has not
    started, so it goes back. Robot: R0 0-5, A 5-17, C 17-26, D 26-29; level 2 from 32:
    H2 32-37, B 32-42, E 42-46 (46 s; locked-in picks gave 48 s, no rescheduling 70 s)."""
    cell = replace(parse_cell(KCELL), scheduler=SchedulerConfig("paper", False))  # Alg. 2
    plan = plan_of(cell, "J", [["H1"], ["H2"], []], [["R0"], ["A", "B", "C", "E"], ["D"]])
    sc = scenario_of({"human": {"durations": {"H1": 32.0}}}, cell)
    run = simulate(cell, sc, planner=fixed_planner({"J": plan}))
    (job,) = run.result["jobs"]
    robot = [(e["task"], e["level"], e["start"]) for e in job["timeline"]
             if e["agent"] == Agent.ROBOT.value]
    assert robot == [("R0", 1, 0.0), ("A", 1, 5.0), ("C", 1, 17.0), ("D", 1, 26.0),
                     ("B", 2, 32.0), ("E", 2, 42.0)]
    assert job["makespan"] == pytest.approx(46.0)


def test_moves_not_started_go_back_when_a_delegate_ends_the_humans_level(paper_cell):
    """T1 and T2 pulled into level 1 (robot on T1, T2 not started); the human delegates T5,
    its last task of the level: nothing is left to overlap, so T2 goes back to level 2 and
    the robot does T5 next, as the plan's level barrier wants."""
    ctx = context(paper_cell, "J1")
    ex = Execution(schedule=from_lists([["T5"], ["T9"]], [[], ["T1", "T2"]]),
                   human="T8", robot=None, finished=frozenset({"T3", "T4", "T6", "T7"}))
    ex, _ = step(ex, ctx, ScanInputs(human_estimate=("T8", 15.0)))  # t_res 25: T1 + T2 fit
    assert ex.robot == "T1" and ex.pulled == ("T2",)
    # T8 done, T5 delegated: the robot's level 1 is now T2 (a move) and T5 (the delegate)
    ex = Execution(schedule=from_lists([[], ["T9"]], [["T2", "T5"], []]), human=None,
                   robot="T1", finished=ex.finished | {"T8"}, pulled=("T2",),
                   origin=((1, ("T1", "T2")),))
    ex, actions = step(ex, ctx, ScanInputs(robot_ready=False, robot_remaining=5.0))
    (r,) = [a for a in actions if isinstance(a, Rescheduled)]
    assert (r.tasks, r.returned) == ((), ("T2",))
    assert ex.schedule.robot == (("T5",), ("T2",)) and ex.pulled == ()


def test_a_delegate_keeps_the_moves_undoable(paper_cell):
    """The bus demo's case: T1 (started) and T2 (not started) pulled into level 1, the human
    on T5, its last task of the level, delegates it: the message must not make the move of
    T2 final — T2 goes back to level 2 and T5 is the robot's next task."""
    from cellctl.core.scheduler.execution import Message

    ctx = context(paper_cell, "J1")
    ex = Execution(schedule=from_lists([[], ["T9"]], [["T2"], []]), human="T5", robot="T1",
                   finished=frozenset({"T3", "T4", "T6", "T7", "T8"}), pulled=("T2",),
                   origin=((1, ("T1", "T2")),))
    msg = Message(Agent.HUMAN, "delegate", "T5", time=50.7)
    ex, actions = step(ex, ctx, ScanInputs(messages=(msg,), robot_ready=False,
                                           robot_remaining=10.0))
    assert ex.schedule.robot == (("T5",), ("T2",)) and ex.pulled == ()
    assert ex.human is None and ex.robot == "T1"
