"""The cell chart runs the level loop it draws (DESIGN §11): the scheduler's decisions —
level started, job done, the plan's pause, a fault — arrive as triggers of its machine, so the
transitions a shift takes are planning → level → (next level …) → (rest) → end → next job."""

from __future__ import annotations

import dataclasses
import logging

import structlog
from structlog.testing import capture_logs

from cellctl.core.cellfile import parse_cell
from cellctl.core.model import Agent, SchedulerConfig
from cellctl.core.scheduler.dynamic import ScanInputs
from cellctl.core.scheduler.execution import Message
from cellctl.runtime.sim.simulate import fixed_planner, simulate
from statecharts.cell import CellChart
from statecharts.commands import CellFault, JobEnded


def _cell_moves(run_it) -> list[tuple[str, str, str]]:
    """(trigger, source, dest) of every cell-chart transition but the scan's internal step."""
    structlog.configure(wrapper_class=structlog.make_filtering_bound_logger(logging.INFO))
    try:
        with capture_logs() as logs:
            run_it()
    finally:
        structlog.configure(wrapper_class=structlog.make_filtering_bound_logger(logging.WARNING))
    return [(e["trigger"], e["source"], e["dest"]) for e in logs
            if e["event"] == "transition" and e["chart"] == "cell" and e["trigger"] != "scan"]


JOB = [("planned", "job_planning", "job_level"),
       ("level_started", "job_level", "job_level"),  # two levels: one boundary inside
       ("job_done", "job_level", "job_end"),
       ("evaluate", "job_end", "job_quality")]


def test_a_two_job_shift_takes_the_level_loop(paper_cell, paper_j1, plan_of):
    j2 = plan_of(paper_cell, "J2", [["T3"], ["T1", "T2"]], [["T4"], ["T5", "T6"]])
    out = {}
    moves = _cell_moves(lambda: out.setdefault("run", simulate(
        paper_cell, planner=fixed_planner({"J1": paper_j1, "J2": j2}))))
    assert out["run"].ok
    assert moves == [("begin", "idle", "job_planning"), *JOB,
                     ("next_job", "job_quality", "job_planning"), *JOB,
                     ("next_job", "job_quality", "ended")]


def test_the_plans_pause_is_the_rest_state_and_the_job_ends_at_c(paper_cell, paper_j1,
                                                                  plan_of):
    """A plan whose c is 20 s above its level loads (hand-made: c = 85 s nominal)."""
    rested = dataclasses.replace(paper_j1, cycle_time=paper_j1.cycle_time + 20.0)
    j2 = plan_of(paper_cell, "J2", [["T3"], ["T1", "T2"]], [["T4"], ["T5", "T6"]])
    out = {}
    moves = _cell_moves(lambda: out.setdefault("run", simulate(
        paper_cell, planner=fixed_planner({"J1": rested, "J2": j2}))))
    j1 = moves[:moves.index(("next_job", "job_quality", "job_planning"))]
    assert j1[-3:] == [("job_done", "job_level", "job_rest"), ("rest_over", "job_rest", "job_end"),
                       ("evaluate", "job_end", "job_quality")]
    assert ("job_rest" not in {d for _, _, d in moves[len(j1):]})  # J2 has no pause
    job = out["run"].result["jobs"][0]
    assert job["makespan"] >= 85.0 + 20.0 - 1e-6
    pause = [e for e in job["timeline"] if e["task"] == "pause"]
    assert len(pause) == 1 and pause[0]["end"] >= 105.0 - 1e-6


def test_a_scheduler_fault_is_the_fail_trigger_out_of_the_level(small_cell, plan_of):
    """R1 only the robot can do: its delegate (a failed task) is refused and the cell stops.
    Under the paper's Reschedule, so that the robot holds R1, its plan's first task (the
    default may take another first: its critical task)."""
    chart = CellChart(dataclasses.replace(small_cell, scheduler=SchedulerConfig("paper", False)))
    plan = plan_of(small_cell, "J", [["H1"]], [["R1", "A", "B"]])

    def run() -> None:
        chart.begin()
        chart.planned(plan=plan)
        chart.scan(inputs=ScanInputs(messages=(
            Message(Agent.ROBOT, "delegate", "R1", 1.0, why="fault code 1"),),
            robot_ready=False))

    moves = _cell_moves(run)
    assert moves[-2:] == [("planned", "job_planning", "job_level"),
                          ("fail", "job", "fault")]  # declared from any state of the job
    assert chart.state == "fault"
    (fault,) = [c for c in chart.drain() if isinstance(c, CellFault)]
    assert "R1" in fault.reason and fault.reason == chart.fault_reason
    assert not chart.ignored


def test_a_job_done_while_paused_still_takes_the_plans_pause(small_cell_data, plan_of):
    """The last tasks finish during a hold (a service stop): the job rests to its c, then
    ends (the rest trigger was declared from the level only, and the job stayed paused)."""
    data = {**small_cell_data, "jobs": {"J": {"tasks": ["R1", "H1"]}},
            "scheduler": {"rest": "plan"}}
    cell = parse_cell(data)
    plan = plan_of(cell, "J", [["H1"]], [["R1"]])  # c = 20 s (H1), R1 8 s
    chart = CellChart(cell)
    chart.begin()
    chart.planned(plan=dataclasses.replace(plan, cycle_time=40.0))
    chart.hold_for_stop()
    assert chart.is_job_paused()
    for t, msg in ((8.0, Message(Agent.ROBOT, "done", "R1", 8.0)),
                   (20.0, Message(Agent.HUMAN, "done", "H1", 20.0))):
        chart.now = t
        chart.scan(inputs=ScanInputs(messages=(msg,), robot_ready=True))
    assert chart.is_job_rest() and chart.wake_at == 40.0
    chart.now = 40.0
    chart.scan(inputs=ScanInputs(robot_ready=True))
    assert chart.is_ended()
    (ended,) = [c for c in chart.drain() if isinstance(c, JobEnded)]
    assert ended.makespan == 40.0
