"""Why the robot aborts is a state (DESIGN §11): a task past its timeout is `overdue` and ends
in `failed` with the robot's delegate; an abort the cell asked for is `aborting` and homes."""

from __future__ import annotations

from cellctl.core.model import Agent
from statecharts.commands import Notify, RobotCommand, TaskEnded
from statecharts.robot import RobotChart


def _robot_on(task: str) -> RobotChart:
    r = RobotChart()
    r.begin()
    r.execute(task=task, level=0)
    r.drain()
    return r


def test_a_timeout_aborts_as_overdue_and_delegates_the_task():
    r = _robot_on("T3")
    r.timeout()
    assert r.is_overdue() and not r.is_aborting()
    r.home()  # the cell decides only once the delegate is in: not taken while overdue
    r.aborted(time=30.0)
    assert r.is_failed() and not r.ready
    out = r.drain()
    assert [c.code for c in out if isinstance(c, RobotCommand)] == ["abort"]
    assert [(c.task, c.outcome, c.time) for c in out if isinstance(c, TaskEnded)] == [
        ("T3", "aborted", 30.0)]
    (note,) = [c.message for c in out if isinstance(c, Notify)]
    assert (note.source, note.kind, note.task, note.why) == (Agent.ROBOT, "delegate", "T3",
                                                             "timeout")
    assert dict(r.ignored) == {"home": 1}


def test_an_asked_abort_homes_whatever_its_reason_and_the_timeout_after_it_is_ignored():
    for why in ("reassign", "stop", "timeout"):  # a reason word is not a state
        r = _robot_on("T2")
        r.abort(why=why)
        assert r.is_aborting()
        r.timeout()  # the timer fires while the abort is under way: still aborting
        r.aborted(time=3.0)
        assert r.is_homing()
        assert not [c for c in r.drain() if isinstance(c, Notify)]


def test_a_task_that_ends_while_overdue_is_done():
    """The robot finished before the abort reached it (DESIGN §7.1): it keeps done."""
    r = _robot_on("T4")
    r.timeout()
    r.finished(time=31.0)
    assert r.ready
    notes = [c.message for c in r.drain() if isinstance(c, Notify)]
    assert [(m.kind, m.task) for m in notes] == [("done", "T4")]


def test_no_robot_transition_is_guarded_by_a_flag():
    """Read from the running machine: no transition of any trigger has a condition."""
    machine = RobotChart().machine
    assert set(machine.events) >= {"abort", "aborted", "timeout"}
    guarded = [(e, t.source) for e in machine.events for t in machine.get_transitions(trigger=e)
               if t.conditions]
    assert guarded == []
