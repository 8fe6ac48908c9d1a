"""The controller a cell PC runs (`cellctl run`, and `cellctl demo` over the simulated buses).

Wires one shift together: the journal (opened first: a journal that cannot be used stops
everything before a wire is touched), the resume point it holds, the robot poller and the
panel driver on their I/O threads, the wrist stream, the planning worker, and the scan runner
with its charts. Start-up checks (Modbus reachable — and the robot command of a resumed shift
reconciled with what the robot says it has taken —, the robot ready with its program PLAYING,
the panel's heartbeat) are reported as they pass. During the shift every scan's records are
committed to the journal before the scan's output image goes out.
"""

from __future__ import annotations

import dataclasses
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from cellctl import logs
from cellctl.core.model import Cell
from cellctl.monitoring import monitor_for_cell
from cellctl.runtime.faces.cell_snapshot import SnapshotBoard
from cellctl.runtime.faces.publish import SnapshotPublisher
from cellctl.runtime.faces.screen import ScreenServer
from cellctl.runtime.faces.screen_state import LastAnswer, screen_state
from cellctl.runtime.ports.bus_world import BusWorld
from cellctl.runtime.ports.plant import PlantDesk, PlantInbox
from cellctl.runtime.ports.robot_poller import RobotPoller
from cellctl.runtime.scan.clock import AcceleratedClock
from cellctl.runtime.scan.image import OutputImage, snapshot_json
from cellctl.runtime.scan.loop import ScanRunner
from cellctl.runtime.service.adoption import reconcile_intent
from cellctl.runtime.service.downtime import Downtime, boot_id, downtime
from cellctl.runtime.service.journal import Journal
from cellctl.runtime.service.journal_writer import JournalWriter
from cellctl.runtime.service.planning import WorkerPlanning
from cellctl.runtime.service.record import Recorder, to_record
from cellctl.runtime.service.resume import (
    Resume,
    execution_to_json,
    plant_hold,
    resume_point,
    shift_jobs,
)
from drivers.panel import PanelDriver
from drivers.robot_modbus import ModbusRobot
from drivers.wrist_stream import WristStream
from statecharts.commands import Answered, CellFault

_log = logs.get_logger("cellctl.runtime.service.controller")
COMMIT_TIMEOUT_MS = 2000.0  # [journal] commit_timeout_ms
Report = Callable[[str, bool, str], None]  # check name, passed, detail


class StartupError(Exception):
    """A start-up check did not pass in time; the message is the one-line reason."""


class StoppedAtStartup(Exception):
    """SIGTERM came while the start-up checks were waited for: nothing was started."""


def wall_speed_cell(cell: Cell, speed: float) -> Cell:
    """The cell with its scan period stretched by the clock's speed: a scan keeps its wall
    time for the wires at any speed."""
    return dataclasses.replace(cell, scan_period_ms=cell.scan_period_ms * speed)


class Controller:
    """One shift of one cell against the robot and panel its file names."""

    def __init__(self, cell: Cell, *, speed: float = 1.0, journal: Journal | None = None,
                 reschedule: bool = True, first_plan: Any = None,
                 board: SnapshotBoard | None = None,
                 screen: ScreenServer | None = None) -> None:
        self.cell = wall_speed_cell(cell, speed)
        self.speed = speed
        self.journal = journal
        self.resume: Resume | None = None
        start_at = 0.0
        self.complete = False  # the journal's last shift is over (ended or faulted)
        self.down_s = 0.0
        self.downtime: Downtime | None = None
        records: list[dict[str, Any]] = []
        if journal is not None:
            records = journal.records()
            self.resume = resume_point(cell, records)
            self.complete = self.resume is None and any(
                r["kind"] in ("shift_ended", "fault") for r in records)
            if self.resume is not None:  # the cell clock goes on, the downtime included
                self.downtime = downtime(self.resume)
                self.down_s = self.downtime.seconds
                start_at = self.resume.last_t + self.down_s * speed
                # the jobs the shift started with and those the plant queued since
                cell = dataclasses.replace(cell, shift=shift_jobs(cell, records))
                self.cell = wall_speed_cell(cell, speed)
        self.held = plant_hold(records) if self.resume is not None else None
        self.waiting = False  # no shift to run: scan until the plant's StartShift
        self.clock = AcceleratedClock(speed, start=start_at)
        self.driver = ModbusRobot.from_cell(self.cell.robot or {}, speed=speed)
        self._reconciled = threading.Event()
        self._adopt: str | None = None
        self._finished_down = False  # the adopted task ended while the controller was down
        self.poller = RobotPoller(self.driver, before_start=self._reconcile)
        self.panel = PanelDriver.from_cell(self.cell)
        self.monitor = monitor_for_cell(cell)
        stream = cell.monitoring.stream
        wrists = (WristStream.from_url(stream)
                  if stream and cell.monitoring.method == "oedtw" else None)
        self.world = BusWorld(self.cell, self.poller, self.panel, wrists, self.monitor)
        if screen is None and cell.screen is not None:  # served by run only with [screen]
            screen = ScreenServer.from_cell(dict(cell.screen),
                                            Path(cell.path).parent if cell.path else None)
        self.screen = screen
        self.world.screen = screen
        self._last_answer = LastAnswer()
        self.planning = WorkerPlanning(first=first_plan)
        self.runner = ScanRunner(self.cell, self.world, self.clock, self.planning,
                                 self.monitor, reschedule=reschedule, start_at=start_at)
        self.recorder = Recorder(self.cell)
        for r in records:  # the journal read once at start-up: resume point and report
            self.recorder.apply(r)
        self._buffer: list[dict[str, Any]] = []
        self._last_ex: Any = None
        self._fault_snapshots = False
        self.panel.on_press = self.runner.wake.set  # a press is scanned when it arrives
        if screen is not None:
            screen.on_press = self.runner.wake.set
        self.runner.trail.observers.append(self._observe)
        self.runner.emit = self._output
        self.runner.before_scan.append(self._journal_health)
        self.on_scan: list[Callable[[float], None]] = []
        conf = self.cell.journal or {}
        self.commit_timeout_s = float(conf.get("commit_timeout_ms", COMMIT_TIMEOUT_MS)) / 1000
        self.writer = JournalWriter(journal) if journal is not None else None
        self.journal_fault: str | None = None
        if self.resume is not None and self.resume.last_seq:
            self.world.last_seq = self.resume.last_seq
        # the plant's face (DESIGN §8): requests into the input image, a snapshot out
        self.inbox = PlantInbox()
        self.runner.inbox = self.inbox
        self.runner.desk = PlantDesk(self.runner, self.start_shift)
        self.board = board if board is not None else SnapshotBoard()
        self.publisher = SnapshotPublisher(  # each scan's view shown once it is committed
            self.runner, self.board, lambda: self.world.robot_reason, lambda: self.journal_fault)

    # start-up ---------------------------------------------------------------------------
    def start_io(self) -> None:
        """The buses up: the I/O threads and the planning worker started."""
        self.planning.start()
        if self.screen is not None:
            self.screen.start()
        self.world.start()

    def start(self, timeout_s: float, report: Report,
              tick: Callable[[], None] | None = None) -> None:
        """Start the I/O (if not yet) and wait for the start-up checks, each reported as it
        passes; StartupError when one has not passed within `timeout_s` (0: wait for ever,
        the service's way: the robot may be powered after the cell PC). `tick` is called
        while waiting (the watchdog)."""
        if not self.world.started:
            self.start_io()
        deadline = time.monotonic() + timeout_s if timeout_s > 0 else float("inf")
        checks: list[tuple[str, Callable[[], str | None]]] = [
            ("Modbus reachable", self._modbus),
            ("robot ready (program PLAYING)", self._robot_ready),
            ("panel heartbeat", self._panel),
        ]
        for name, check in checks:
            why = check()
            told = None
            while why is not None and time.monotonic() < deadline:
                if self.runner.stopping is not None:  # SIGTERM: the service is stopped
                    raise StoppedAtStartup(f"stopped while waiting for: {name}: {why}")
                if why != told:
                    report(f"waiting: {name}", False, why)
                    told = why
                if tick is not None:
                    tick()
                time.sleep(0.05)  # the wires' events wait for the first scan: none lost
                why = check()
            if why is not None:
                report(name, False, why)
                raise StartupError(f"start-up check failed: {name}: {why}")
            report(name, True, "")
        if self._adopt is not None:
            self.world.adopt(self._adopt)

    def _modbus(self) -> str | None:
        st = self.poller.state
        if self.poller.error:
            return self.poller.error
        if not (st.connected and self._reconciled.is_set()):
            return "; ".join(st.faults) or "not connected"
        return None

    def _robot_ready(self) -> str | None:
        st = self.poller.state
        return None if st.ok else "; ".join(st.faults) or "robot not ready"

    def _panel(self) -> str | None:
        return None if self.panel.online else (
            f"no heartbeat from panel node {self.panel.node:#04x}")

    async def _reconcile(self, driver: ModbusRobot) -> None:
        """On the poller's thread, before its scans: a resumed shift's robot command is
        adopted only when the robot holds exactly it — CMD_SEQ, CMD_CODE and CMD_PROGRAM as
        the journal's last command — never a number an earlier shift, a foreign client or
        a torn withdrawal left there (DESIGN §8)."""
        intent = self.resume.robot if self.resume is not None else None
        position = (self.resume.position + 1) if self.resume else 1
        try:
            r = await reconcile_intent(driver, self.cell, intent, position,
                                       lambda: self.poller.stopping)
            if r is not None and r.ours and intent is not None:  # else it never reached
                self._adopt = intent.task  # the robot: the chart writes it anew
                self._finished_down = r.finished
        finally:
            self._reconciled.set()

    # the shift --------------------------------------------------------------------------
    def _begin_journal(self) -> None:
        """The shift's first records, once the start-up checks have passed (a start that
        fails leaves the journal as it was)."""
        j, r = self.journal, self.resume
        if j is None:
            return
        if r is None:
            if j.records():
                self.recorder = Recorder(self.cell)  # a new shift: the report starts afresh
            j.new_shift()
            j.add({"kind": "shift_started", "t": 0.0, "cell": self.cell.name,
                   "speed": self.speed, "cell_path": str(Path(self.cell.path).resolve())
                   if self.cell.path else None, "boot_id": boot_id()})
        else:
            d = self.downtime
            rec = {"kind": "resumed", "t": self.runner.start_at, "down_s": self.down_s,
                   "position": r.position + 1, "adopted": self._adopt,
                   "adopted_finished": self._finished_down, "in_hand": r.in_hand,
                   "boot_id": boot_id(), "last_t": r.last_t,
                   "downtime": None if d is None else {"start": r.last_t,
                                                       "end": self.runner.start_at,
                                                       "clock": d.clock, "capped": d.capped}}
            j.add(rec)
            self.recorder.apply(rec)
        j.commit()

    def run(self) -> dict[str, Any]:
        """Scan the shift (resumed where the journal left it); the `sim --json` result."""
        if self.waiting:  # nothing to run until the plant starts a shift
            _log.info("waiting for the plant's StartShift", job=None, level=None, task=None,
                      agent=None)
            self.runner.run(begin=lambda: None)
            return self.result()
        self._begin_journal()
        r = self.resume
        begin = None
        if r is not None:
            self.world.position = r.position
            chart = self.runner.cellchart
            if r.plan is None:
                chart.position, chart.jq = r.position, r.state

                def begin() -> None:
                    chart.begin()
            else:
                def begin() -> None:
                    chart.resumed(position=r.position, state=r.state, plan=r.plan, t0=r.t0,
                                  execution=r.execution, started=r.started, work=r.work)
            _log.info("shift resumed", job=self.cell.shift[r.position], position=r.position + 1,
                      at=round(self.runner.start_at, 3))
            if self.held is not None:  # the plant's Hold stands until its Release
                self.runner.cellchart.hold_plant(self.held)
        self.runner.run(begin=begin)
        return self.result()

    def start_shift(self, jobs: list[str]) -> None:
        """The plant's StartShift, on the scan thread once the last shift is complete: a new
        journal shift with these jobs, the cell chart afresh, the first plan asked for."""
        from statecharts.cell import CellChart

        self._commit_buffer()
        self.cell = dataclasses.replace(self.cell, shift=tuple(jobs))
        old = self.runner.cellchart
        chart = CellChart(self.cell, reschedule=old.reschedule)
        chart.now = self.runner.now
        self.runner.cellchart = chart
        self.recorder = Recorder(self.cell)
        self._last_ex = None
        self.waiting = False
        if self.journal is not None:
            self.journal.new_shift()
            rec = {"kind": "shift_started", "t": self.runner.now, "cell": self.cell.name,
                   "speed": self.speed, "jobs": list(jobs), "cell_path":
                   str(Path(self.cell.path).resolve()) if self.cell.path else None,
                   "boot_id": boot_id()}
            if self.writer is not None:
                self.writer.submit([rec], None)
        chart.begin()

    def result(self) -> dict[str, Any]:
        return self.recorder.result(max(self.runner.now, self.recorder.last_t))

    def _observe(self, cmd: Any, level: int | None) -> None:
        if isinstance(cmd, CellFault):
            self._fault_snapshots = True
        if isinstance(cmd, Answered) and cmd.answer.message.source.value == "human":
            a = cmd.answer
            self._last_answer = LastAnswer(a.message.kind, a.task or a.message.task,
                                           "accepted" if a.accepted else "refused", a.reason)
        rec = to_record(cmd, level)
        if rec is not None and rec["kind"] != "robot_command":  # the world's, with its seq
            rec.setdefault("t", self.runner.now)
            self._buffer.append(rec)
            self.recorder.apply(rec)

    def _commit_buffer(self) -> None:
        """The records buffered so far, committed now (before a new shift begins)."""
        recs, self._buffer = self._buffer, []
        if self.writer is not None:
            self.writer.submit(recs, None)
            self.writer.drain()

    def _output(self, out: OutputImage, answer: Callable[[], None]) -> None:
        """The scan's output image: its records to the journal's writer, which hands the
        image to the I/O threads once they are committed (DESIGN §8; the scan never waits
        on fsync). The records include each robot command with its CMD_SEQ."""
        now = out.time
        state = screen_state(self.runner, self.world.robot_reason, self._last_answer)
        self.world.human_next = state.next  # a keypad's DELEGATE chooses among them
        if self.screen is not None:  # a small frozen value: the screen's thread reads it
            self.screen.publish(state)
        actions = self.world.prepare(out)
        recs, self._buffer = self._buffer, []
        recs += self.world.records
        self.world.records.clear()
        ex = self.runner.cellchart.ex
        if ex is not None and ex != self._last_ex:
            self._last_ex = ex
            recs.append({"kind": "execution", "t": now, "job": self.runner.cellchart.job,
                         "execution": execution_to_json(ex)})
        if self._fault_snapshots:  # what the last scans saw and did, for the fault's post-mortem
            self._fault_snapshots = False
            recs.append({"kind": "snapshots", "t": now,
                         "scans": [snapshot_json(s) for s in self.runner.snapshots]})

        published = self.publisher.take()  # this scan's snapshot, shown once committed
        def release() -> None:  # committed: the outputs go out, the plant hears its answers
            self.world.release(actions)
            answer()
            published()
        if self.writer is not None:
            self.writer.submit(recs, release)
        else:
            release()
        for hook in self.on_scan:
            hook(now)

    def _journal_health(self, now: float) -> None:
        """Each scan: a journal that cannot be written (or a commit slower than the bound)
        holds the cell — nothing new starts, the task in hand runs to its end, the display
        shows fault — until a commit succeeds again (DESIGN §12)."""
        why = self.writer.fault(self.commit_timeout_s) if self.writer is not None else None
        if why == self.journal_fault:
            return
        chart = self.runner.cellchart
        if why is not None and self.journal_fault is None:
            _log.error("holding the cell", reason=why, job=chart.job, agent="cell")
            chart.hold("journal", why)
        elif why is None:
            _log.warning("journal written again: the shift goes on", job=chart.job,
                         agent="cell")
            chart.release("journal")
        self.journal_fault = why
        self.world.journal_reason = why

    def stop(self, mode: str) -> None:
        self.runner.request_stop(mode)

    def close(self) -> None:
        """Shut down in order whatever fails on the way: the last records committed if the
        disk lets us (never raising), then the poller, the panel, the worker (DESIGN §8)."""
        steps: list[tuple[str, Callable[[], Any]]] = []
        if self.writer is not None:
            if self.runner.stopped:
                self.writer.submit([{"kind": "stopped", "t": self.runner.now,
                                     "mode": self.runner.stopping}], None)
            steps.append(("journal writer", lambda: self.writer.close(3.0)))
        steps.append(("robot poller flush", lambda: self.poller.flush(2.0)))
        if self.screen is not None:
            steps.append(("operator screen", self.screen.close))
        steps += [("buses", self.world.close), ("planning worker", self.planning.close)]
        if self.journal is not None:
            steps.append(("journal", self.journal.close))
        for name, step in steps:
            try:
                step()
            except Exception as e:  # noqa: BLE001 - shutdown goes on
                _log.warning("shutdown step failed", step=name, reason=str(e))
