"""Planning off the scan (DESIGN §8): the worker's plan arrives as a later input, the caller
never waits; a worker that dies or overruns is a plan with status "error" and the reason."""

from __future__ import annotations

import dataclasses
import functools
import multiprocessing
import sys
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import planners  # noqa: E402

from cellctl.core.cellfile import load_cell  # noqa: E402
from cellctl.core.model import JobQualityState  # noqa: E402
from cellctl.runtime.service.planning import WorkerPlanning  # noqa: E402

CELL = Path(__file__).resolve().parents[2] / "examples" / "paper_cell.toml"


def _planner_processes() -> list[multiprocessing.process.BaseProcess]:
    """The live planning workers among this process's children (multiprocessing's own list)."""
    return [p for p in multiprocessing.active_children() if p.name == "cellctl-planner"]


def _poll_until(w: WorkerPlanning, timeout: float):
    end = time.monotonic() + timeout
    polls = 0
    while time.monotonic() < end:
        plan = w.poll()
        polls += 1
        if plan is not None:
            return plan, polls
        time.sleep(0.01)
    raise AssertionError("no plan")


def test_the_plan_arrives_later_and_the_caller_goes_on(tmp_path: Path) -> None:
    """The worker's solve is held until the test opens the gate: polls meanwhile return at
    once with nothing (were a poll to wait for the solve, the polling thread would never end:
    its join's timeout is only a hang guard); then the plan arrives as a later poll's answer."""
    cell = load_cell(CELL)
    gate = tmp_path / "go"
    w = WorkerPlanning(functools.partial(planners.waits_for, str(gate)))
    try:
        w.start()
        w.submit(cell, "J1", JobQualityState())
        answers: list = []
        poller = threading.Thread(target=lambda: answers.extend(w.poll() for _ in range(50)),
                                  daemon=True)
        poller.start()
        poller.join(60)
        assert not poller.is_alive(), "a poll waited for the held solve"
        assert answers == [None] * 50 and w.busy
        gate.touch()
        plan, _ = _poll_until(w, 60)
        assert plan.ok and abs(plan.objective - 6.3) < 1e-6 and plan.cycle_time == 85
        assert not w.busy
    finally:
        w.close()


def test_a_dead_worker_is_an_error_plan_with_the_reason() -> None:
    cell = load_cell(CELL)
    w = WorkerPlanning(planners.dies)
    try:
        w.submit(cell, "J1", JobQualityState())
        plan, _ = _poll_until(w, 60)
        assert plan.status == "error" and "planning worker died" in plan.reason
        assert plan.job == "J1" and not w.busy
    finally:
        w.close()


def test_an_overrunning_worker_is_killed_with_the_reason() -> None:
    cell = dataclasses.replace(load_cell(CELL), assignment=dataclasses.replace(
        load_cell(CELL).assignment, time_limit_s=0.2))
    w = WorkerPlanning(planners.hangs, grace_s=0.5)
    try:
        w.submit(cell, "J1", JobQualityState())
        plan, _ = _poll_until(w, 60)
        assert plan.status == "error" and "did not answer within the deadline" in plan.reason
        assert _planner_processes() == []  # killed ...
        w.start()
        assert len(_planner_processes()) == 1  # ... and a fresh one is spawned for the next job
    finally:
        w.close()


def test_messages_while_planning_are_answered_not_allowed_now() -> None:
    from cellctl.core.model import Agent
    from cellctl.core.scheduler.dynamic import ScanInputs
    from cellctl.core.scheduler.execution import Message, ReplyCode
    from statecharts.cell import CellChart
    from statecharts.commands import Answered, PlanJob

    chart = CellChart(load_cell(CELL))
    chart.begin()
    assert chart.state == "job_planning" and chart.display == "planning"
    assert any(isinstance(c, PlanJob) for c in chart.drain())
    msgs = (Message(Agent.HUMAN, "done", "T5", 1.0), Message(Agent.HUMAN, "delegate", None, 1.0))
    chart.scan(inputs=ScanInputs(messages=msgs))
    replies = [c for c in chart.drain() if isinstance(c, Answered)]
    assert [r.answer.code for r in replies] == [ReplyCode.NOT_ALLOWED_NOW] * 2
    assert all("planning job J1" in r.answer.reason for r in replies)
    assert chart.state == "job_planning"
