"""The scan's side of the snapshot: after each scan, the cell as one `CellSnapshot`.

`SnapshotPublisher` hangs on a scan runner: a trail observer counts what happened (jobs and
tasks done, messages accepted and refused, faults) and queues the events the plant must hear
of, and a hook after the scan's commit builds the snapshot from the charts and swaps it into
the board. It runs on the scan thread and only reads: no lock, no I/O, no wait.

Behind a journal (`defer`), what a scan publishes — its snapshot and its events — is handed to
the scan's output release and reaches the board only once that scan's records are committed
(DESIGN §8: nothing goes out before it is journaled): a plant never sees a job done, a fault
or a counter that a crash could take back. Without a journal (sim, demo) it is published at
once. While the journal cannot be written nothing of the held scans is shown: the board gets
the last committed snapshot marked OutOfService with the journal's reason (and a fault event
once) — like the panel's cell state, a view that carries no decision.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import replace
from typing import Any

from cellctl import logs
from cellctl.core.levels import level_number
from cellctl.core.model import Agent
from cellctl.runtime.faces.cell_snapshot import (
    OUT_OF_SERVICE,
    AgentView,
    CellSnapshot,
    Counters,
    MetricView,
    SnapshotBoard,
    machinery_state,
)
from cellctl.runtime.ports.plant import PlantCall
from statecharts.commands import (
    Answered,
    CellFault,
    Held,
    JobEnded,
    JobStarted,
    Released,
    ShiftEnded,
    TaskEnded,
)
from statecharts.robot import HOME

_log = logs.get_logger("cellctl.runtime.faces.publish")


class SnapshotPublisher:
    """Publishes the runner's cell into `board` after every scan."""

    def __init__(self, runner: Any, board: SnapshotBoard, robot_reason: Any = None,
                 journal_reason: Callable[[], str | None] | None = None) -> None:
        self.runner, self.board = runner, board
        self.robot_reason = robot_reason  # () -> str | None: why the robot is not ready
        self.counters = Counters()
        self.seq = 0
        self._last: CellSnapshot | None = None
        # behind a journal (`journal_reason`: why it cannot be written now), each scan's
        # publication waits for `take()`'s release
        self.defer = journal_reason is not None
        self._events: list[tuple[str, str, int]] = []  # this scan's, published with it
        self._ready: list[Callable[[], None]] = []  # deferred publications, in scan order
        self.journal_reason = journal_reason or (lambda: None)
        self._outage: str | None = None
        self._in_job = False  # between a JobStarted and its JobEnded (the idle counters)
        self._was: tuple[float, bool, bool] | None = None  # last scan: time, idle H, idle R
        runner.trail.observers.append(self._observe)
        runner.before_output.append(self._publish)

    def take(self) -> Callable[[], None]:
        """The publications deferred so far, as one call for the scan's output release
        (run on the journal's writer thread once the scan's records are committed)."""
        ready, self._ready = self._ready, []

        def publish() -> None:
            for pub in ready:
                pub()
        return publish

    def _event(self, kind: str, message: str, severity: int = 200) -> None:
        self._events.append((kind, message, severity))

    def _count(self, **inc: int) -> None:
        c = self.counters
        self.counters = replace(c, **{k: getattr(c, k) + v for k, v in inc.items()})

    def _observe(self, cmd: Any, level: int | None) -> None:
        try:
            self._note(cmd)
        except Exception as e:  # noqa: BLE001 - the plant's face never stops the scan
            _log.error("snapshot: event not noted", error=repr(e), job=None, level=None,
                       task=None, agent=None)

    def _note(self, cmd: Any) -> None:
        chart = self.runner.cellchart
        if isinstance(cmd, TaskEnded) and cmd.outcome == "done":
            self._count(tasks_done=1)
        elif isinstance(cmd, Answered):
            self._count(**{"messages_accepted" if cmd.answer.accepted
                           else "messages_refused": 1})
        elif isinstance(cmd, JobStarted):
            self._in_job = True
        elif isinstance(cmd, JobEnded):
            self._in_job = False
            self._count(jobs_done=1)
            self._event("job_done", f"job {cmd.job} done (c = {cmd.makespan:.1f} s)")
        elif isinstance(cmd, CellFault):
            self._count(faults=1)
            self._event("fault", f"fault: {cmd.reason}", severity=800)
        elif isinstance(cmd, ShiftEnded):
            self._event("shift_done", f"shift done ({len(chart.shift)} jobs)")
        elif isinstance(cmd, Held):
            self._event("hold", f"held ({cmd.why})" + (f": {cmd.reason}"
                                                            if cmd.reason else ""), 500)
        elif isinstance(cmd, Released):
            self._event("release", f"released ({cmd.why})")
        elif isinstance(cmd, PlantCall):
            self._count(**{"messages_accepted" if cmd.accepted else "messages_refused": 1})

    def _publish(self, now: float) -> None:
        self.seq += 1
        try:
            self._idle(now)
            snap = self.snapshot(now)
            self._was = (now, self._in_job and not snap.human.task,
                         self._in_job and not snap.robot.task)
        except Exception as e:  # noqa: BLE001 - the plant's face never stops the scan
            _log.error("snapshot not published", error=repr(e), job=None, level=None,
                       task=None, agent=None)
            return
        self._last = snap
        events, self._events = self._events, []
        board = self.board

        def publish() -> None:
            for kind, message, severity in events:
                board.event(kind, message, severity)
            board.publish(snap)
        if not self.defer:
            publish()
            return
        self._ready.append(publish)
        why = self.journal_reason()
        if why and why != self._outage:
            board.event("fault", f"fault: {why}", severity=800)
        self._outage = why
        if why:  # the last committed view, marked: the plant learns why nothing moves
            board.publish(replace(board.latest, state=OUT_OF_SERVICE, display="fault",
                                  reason=why))

    def _idle(self, now: float) -> None:
        """The idle counters: the time since the last scan, for each agent that was idle in
        a running job then (nothing changes between two scans, so a virtual clock's jump
        counts whole)."""
        if self._was is None:
            return
        at, human, robot = self._was
        dt = max(0.0, now - at)
        if dt and (human or robot):
            c = self.counters
            self.counters = replace(c, human_idle_s=c.human_idle_s + dt * human,
                                    robot_idle_s=c.robot_idle_s + dt * robot)

    def snapshot(self, now: float) -> CellSnapshot:
        r = self.runner
        chart = r.cellchart
        plan = chart.plan if chart.is_job(allow_substates=True) or chart.is_ended() else None
        held = chart.plant_hold or ""
        inp = r._input
        robot_why = self.robot_reason() if self.robot_reason is not None else None
        if robot_why is None and inp is not None and not inp.robot.ready:
            robot_why = inp.robot.reason
        panel = inp.panel if inp is not None else None
        return CellSnapshot(
            seq=self.seq, wall=time.time(), cell_time=now,
            state=machinery_state(chart.display, True, bool(held) and chart.is_job_paused()),
            display=chart.display, reason=_reason(chart),
            jobs=tuple(chart.shift), position=(chart.position + 1) if chart.job else 0,
            job=chart.job or "", level=level_number(chart.level) or 0,
            cycle_time=float(plan.cycle_time or 0.0) if plan is not None else 0.0,
            plan_levels=tuple((tuple(lv.human), tuple(lv.robot)) for lv in plan.levels)
            if plan is not None else (),
            solve_time_s=float(plan.solve_time_s) if plan is not None else 0.0,
            gap=float(plan.gap or 0.0) if plan is not None else 0.0,
            human=self._human(now), robot=self._robot(now),
            robot_reason=robot_why or "", panel_ok=panel.ready if panel else True,
            panel_reason=(panel.reason or "") if panel else "",
            metrics=tuple(MetricView(m.name, float(chart.jq.get(m.name).k0), float(m.bound),
                                     m.kind) for m in r.cell.metrics),
            counters=self.counters, held=held, shift_complete=chart.is_ended())

    def _human(self, now: float) -> AgentView:
        r = self.runner
        task = r.human.task
        if task is None:
            return AgentView(status=r.human.state)
        start = r._started.get(Agent.HUMAN, (task, now))[1]
        nominal = r.cell.tasks[task].time(Agent.HUMAN) or 0.0
        left = r.estimate[1] if r.estimate is not None and r.estimate[0] == task else max(
            0.0, nominal - (now - start))
        return AgentView(task, r.human.state, _progress(now - start, left), max(0.0, left))

    def _robot(self, now: float) -> AgentView:
        r = self.runner
        task = r.robot.task
        if task is None or r.robot.ready:
            return AgentView(status=r.robot.state)
        start = r._started.get(Agent.ROBOT, (task, now))[1]
        name = "" if task == HOME else task
        left = max(0.0, r.robot_left)
        return AgentView(name or "home", r.robot.state, _progress(now - start, left), left)


def _progress(elapsed: float, left: float) -> float:
    total = elapsed + left
    return min(1.0, max(0.0, elapsed / total)) if total > 0 else 0.0


def _reason(chart: Any) -> str:
    if chart.is_fault():
        return chart.fault_reason or "fault"
    waits = chart.waiting()
    if chart.is_job_paused() or chart.is_job_planning():
        return next(iter(waits.values()), "")
    return ""
