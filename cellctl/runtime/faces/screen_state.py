"""What the operator screen shows (DESIGN §8, §12 "Operator screen"): one small frozen value
the scan publishes after each scan, and its JSON (the `GET /state` and `/ws` contract).

Built on the scan thread from the charts and the world, read by the screen's own thread:
being immutable, it is handed over by reference with no lock and no copy. The simulated
keypad operator reads the same JSON, so the field names are a contract.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from cellctl.core.levels import level_number
from cellctl.core.model import Agent


@dataclass(frozen=True)
class LastAnswer:
    message: str | None = None
    task: str | None = None
    result: str | None = None  # accepted | refused | no_answer
    reason: str | None = None


@dataclass(frozen=True)
class ScreenState:
    job: str | None = None
    level: int | None = None  # from 1
    cell_state: str = "idle"  # idle, running, planning, paused, rest, fault, done
    reason: str = ""  # why it is paused / faulted / waiting
    human_task: str | None = None
    description: str = ""
    progress: float = 0.0  # elapsed against the nominal time, 0–1
    remaining_s: float | None = None
    next: tuple[str, ...] = ()  # the human's tasks still to start, in the plan's order
    robot_task: str | None = None
    robot_state: str = ""
    last_answer: LastAnswer = field(default_factory=LastAnswer)
    inputs: bool = True  # the screen takes presses (false: view-only)

    def to_json(self) -> dict[str, Any]:
        a = self.last_answer
        return {"job": self.job, "level": self.level, "cell_state": self.cell_state,
                "reason": self.reason,
                "human": {"task": self.human_task, "description": self.description,
                          "progress": round(self.progress, 3),
                          "remaining_s": None if self.remaining_s is None
                          else round(self.remaining_s, 1), "next": list(self.next)},
                "robot": {"task": self.robot_task, "state": self.robot_state},
                "last_answer": {"message": a.message, "task": a.task, "result": a.result,
                                "reason": a.reason}}


def screen_state(runner: Any, robot_reason: str | None, last: LastAnswer) -> ScreenState:
    """The screen's value after a scan (on the scan thread; reads the charts only)."""
    chart = runner.cellchart
    cell = runner.cell
    state = chart.display
    if chart.is_ended():
        state = "done"
    reason = ""
    waiting = chart.waiting()
    if state == "fault":
        reason = chart.fault_reason or ""
    elif state in ("paused", "planning", "rest"):
        reason = waiting.get("human", "")
    elif getattr(chart, "panel_lost", None):
        reason = f"{chart.panel_lost}: the cell pauses at the next level boundary"
    elif robot_reason:
        reason = f"waiting for the operator at the robot: {robot_reason}"
    human = runner.human.task if runner.human.is_working() else None
    desc, progress, remaining = "", 0.0, None
    if human is not None and human in cell.tasks:
        t = cell.tasks[human]
        desc = t.description or ""
        started = runner.started(Agent.HUMAN)
        nominal = t.time(Agent.HUMAN)
        if started is not None and started[0] == human:
            elapsed = max(0.0, runner.now - started[1])
            progress = min(1.0, elapsed / nominal) if nominal > 0 else 1.0
            try:
                remaining = float(runner.monitor.remaining(human, nominal, elapsed))
            except Exception:  # noqa: BLE001 - the screen must never break the scan
                remaining = max(0.0, nominal - elapsed)
    nxt: list[str] = []
    ex = chart.ex
    if ex is not None and not ex.done:
        for li in range(ex.level, ex.schedule.n_levels):
            nxt += [t for t in ex.schedule.level(Agent.HUMAN, li) if t != human]
    robot = runner.robot.task
    return ScreenState(job=chart.job, level=level_number(chart.level), cell_state=state,
                       reason=reason, human_task=human, description=desc, progress=progress,
                       remaining_s=remaining, next=tuple(nxt), robot_task=robot,
                       robot_state=str(runner.robot.state), last_answer=last)
