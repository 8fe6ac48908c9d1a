"""A trigger a chart does not take is counted per chart and trigger and logged (DESIGN §11:
never silent), and the scan's snapshot carries the counts."""

from __future__ import annotations

import logging

import structlog
from structlog.testing import capture_logs

from cellctl.runtime.scan.clock import VirtualClock
from cellctl.runtime.scan.image import snapshot_json
from cellctl.runtime.scan.loop import ScanRunner
from cellctl.runtime.sim.simulate import fixed_planner
from cellctl.runtime.sim.world import SimWorld
from cellctl.runtime.sim.wrist import sim_monitor
from statecharts.human import HumanChart
from statecharts.robot import RobotChart


def _info_logs():
    structlog.configure(wrapper_class=structlog.make_filtering_bound_logger(logging.INFO))
    return capture_logs()


def _quiet() -> None:
    structlog.configure(wrapper_class=structlog.make_filtering_bound_logger(logging.WARNING))


def test_a_trigger_without_a_transition_is_counted_and_logged_with_its_context():
    try:
        with _info_logs() as logs:
            r = RobotChart()
            r.job, r.level = "J1", 0
            r.begin()
            r.execute(task="T2", level=0)
            r.abort(why="reassign")
            r.home()  # no transition from aborting: the homing follows the abort by itself
            r.home()
            r.homed(time=1.0)  # not homing yet either
    finally:
        _quiet()
    assert r.state == "aborting"
    assert dict(r.ignored) == {"home": 2, "homed": 1}
    seen = [e for e in logs if e["event"] == "trigger ignored"]
    assert [(e["trigger"], e["count"]) for e in seen] == [("home", 1), ("home", 2),
                                                          ("homed", 1)]
    for e in seen:
        assert e["chart"] == "robot" and e["state"] == "aborting"
        assert (e["job"], e["level"], e["task"], e["agent"]) == ("J1", 1, "T2", "robot")


def test_each_chart_counts_its_own_and_a_taken_trigger_is_not_counted():
    h, r = HumanChart(), RobotChart()
    h.begin()
    r.begin()
    h.finish(task="T1", time=1.0)  # nothing in hand
    assert dict(h.ignored) == {"finish": 1} and not r.ignored
    h.assign(task="T1", level=0)
    h.finish(task="T1", time=2.0)
    assert h.state == "idle" and dict(h.ignored) == {"finish": 1}


def test_the_scan_snapshot_carries_the_ignored_counts(paper_cell, plan_of, scenario_of):
    """The snapshot's counts are the charts' own at that scan, and JSON for the journal."""
    plan = plan_of(paper_cell, "J1", [["T5", "T7", "T8"], ["T9"]],
                   [["T3", "T4", "T6"], ["T1", "T2"]])
    world = SimWorld(paper_cell, scenario_of({"events": [
        {"job": "J1", "when": {"at": 3.0}, "source": "robot", "message": "emergency_stop"}]}))
    runner = ScanRunner(paper_cell, world, VirtualClock(), fixed_planner({"J1": plan}),
                        sim_monitor(paper_cell, world))
    runner.run()
    last = runner.snapshots[-1]
    charts = {"human": runner.human, "robot": runner.robot, "cell": runner.cellchart}
    assert last.ignored == {n: dict(c.ignored) for n, c in charts.items() if c.ignored}
    assert last.ignored  # this shift has some (a stop's `cleared` to a robot already running)
    before = runner.robot.ignored["execute"]
    runner.robot.execute(task="T1")  # the robot is halted: not taken
    assert runner.robot.state == "halted" and runner.robot.ignored["execute"] == before + 1
    assert snapshot_json(last)["ignored"] == last.ignored
