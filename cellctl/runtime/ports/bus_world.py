"""The scan runner's world over the real buses: the UR10e poller and the CAN panel driver.

The same World face as the in-process simulated cell (read / write / start_job), but every
input comes off a wire through an I/O thread: robot state and events from the robot poller
(drivers/robot_modbus.py on its own thread: runtime/ports/robot_poller.py), button presses and the
panel's health from the panel driver (its own I/O thread), wrist frames from the wrist stream
(its own receiver thread). `read` and `write` only move values in memory — nothing here
touches a socket or waits, so a dead peer shows up as "not ready, because …", never as a
stalled scan. Outputs go the other way: robot commands become poller operations, the human's
task and the cell's state become the panel's display, each answer to a press its reply frame.

Event times are the cell clock's `now` of the scan that read them. Whatever is at the far end —
the simulators of sim_bus or the real cell — this module cannot tell.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

from cellctl import logs
from cellctl.core.levels import level_number
from cellctl.core.model import Agent, Cell
from cellctl.core.scheduler.execution import Message
from cellctl.runtime.faces.screen import ScreenPress
from cellctl.runtime.ports.events import PanelHealth, RobotStatus
from cellctl.runtime.ports.robot_map import RobotTrack, robot_op, robot_status
from cellctl.runtime.ports.robot_poller import RobotPoller
from cellctl.runtime.scan.image import Health, OutputImage
from drivers import ur_registers as ur
from drivers.panel import ButtonPress, PanelDriver
from drivers.panel_codec import CellState, ReplyResult
from drivers.panel_events import (
    PanelAnswered,
    PanelBusError,
    PanelConfigured,
    PanelEmergency,
    PanelLost,
    PanelOnline,
)
from drivers.robot_events import CommandWritten
from drivers.robot_ops import Abort, Execute, Withdraw
from drivers.wrist_stream import WristStream
from statecharts.commands import Answered, RobotCommand, ShowTask

_log = logs.get_logger("cellctl.runtime.ports.bus_world")
STALE_S = 3.0  # the robot's state older than this: the robot is not ready, and says why
_DISPLAY = {"idle": CellState.IDLE, "running": CellState.RUNNING, "paused": CellState.PAUSED,
            "fault": CellState.FAULT, "planning": CellState.PLANNING, "rest": CellState.REST}


class BusWorld:
    """The controller's side of the wires for one shift."""

    def __init__(self, cell: Cell, robot: RobotPoller, panel: PanelDriver,
                 wrists: WristStream | None = None, monitor: Any = None) -> None:
        self.cell = cell
        self.robot = robot
        self.panel = panel
        self.wrists = wrists
        self.monitor = monitor if wrists is not None and hasattr(monitor, "feed") else None
        self.by_number = {t.number: t.name for t in cell.tasks.values()}
        self.home_program = ur.home_program(cell.robot)
        self.position = 0  # the job's position in the shift, from 1 (CMD_JOB, display)
        self.level: int | None = None
        self.track = RobotTrack()  # the execute in flight, its abort, a task reported lost
        self._human_task: str | None = None
        self._presses: list[ButtonPress] = []  # waiting for the cell chart's answer
        self._out: list[Message | RobotStatus | PanelHealth] = []
        self._now = 0.0
        self._state = "idle"
        self._adopted: set[str] = set()  # tasks the robot runs already (a resumed shift)
        self.robot_reason: str | None = "robot not started"
        self.panel_online = False
        self.records: list[dict[str, Any]] = []  # for the journal: what the wires said
        self.started = False
        self._shown: tuple[Any, ...] | None = None
        self._released: tuple[Any, ...] = (None, 0, CellState.IDLE, 0, None)  # on the panel
        self._io: list[Callable[[], None]] = []
        self._wrist_bad = 0
        self.journal_reason: str | None = None  # the journal cannot be written: why
        self.last_seq: int | None = None  # the CMD_SEQ last chosen (a resume: the journal's)
        self.screen: Any = None  # the operator screen (runtime/faces/screen.py): its presses
        self.human_next: tuple[str, ...] = ()  # the human's tasks still to start (a keypad)

    # the World face ---------------------------------------------------------------------
    def start(self) -> None:
        """Start the I/O threads (the robot poller's start-up checks run there)."""
        self.started = True
        self.robot.start()
        self.panel.start()

    def close(self) -> None:
        if self.wrists is not None:
            self.wrists.close()
        self.panel.close()
        self.robot.stop()

    def io_stalled(self, limit_s: float) -> str | None:
        """An I/O thread dead (or silent) for longer than `limit_s`, or None: the service's
        watchdog pings stop on it, so systemd restarts the service (DESIGN §8)."""
        if self.robot.started.is_set() and self.robot.age > limit_s:
            return f"robot I/O silent for {self.robot.age:.1f} s"
        if self.wrists is not None and not self.wrists.alive:
            return "wrist receiver dead"
        return None

    def next_event(self) -> float | None:
        return None  # real time: inputs arrive when they arrive

    def start_job(self, job: str, t0: float) -> None:
        self.position += 1

    def adopt(self, task: str) -> None:
        """A resumed shift: the robot already has `task` (taken before the restart); the
        chart's execute for it is not written again."""
        self._adopted.add(task)
        self.track.task = task

    def read(self, now: float) -> list[Message | RobotStatus | PanelHealth]:
        self._now = now
        self.robot.beat()  # PC_HEARTBEAT: the scan runs (never behind a commit)
        state, events = self.robot.take()
        reason = "; ".join(state.faults) if state.faults else None
        age = self.robot.age
        if age > STALE_S and self.robot.started.is_set():  # the poller stopped publishing
            reason = f"robot state {age:.1f} s old (robot I/O not answering)"
        if reason != self.robot_reason:
            self.robot_reason = reason
        for e in events:
            self._robot_event(e, state)
        for p in self.panel.poll():
            if isinstance(p, ButtonPress):
                self._presses.append(p)
                self._out.append(Message(Agent.HUMAN, p.message, self.by_number.get(p.task), now))
            elif isinstance(p, PanelLost):
                self.panel_online = False
                self.records.append({"kind": "panel_lost", "t": now, "reason": p.reason})
                self._out.append(PanelHealth(now, False, p.reason))
            elif isinstance(p, PanelOnline):
                self.panel_online = True
                self.records.append({"kind": "panel_online", "t": now})
                self._out.append(PanelHealth(now, True))
            elif isinstance(p, PanelAnswered):  # refused by the driver: a message all the same
                names = {1: "done", 2: "delegate", 3: "reassign"}
                self.records.append({
                    "kind": "reply", "t": now, "msg_time": now, "source": "human",
                    "message": names.get(p.command, f"command {p.command}"),
                    "task": self.by_number.get(p.task, str(p.task) if p.task else None),
                    "accepted": False, "reason": p.why, "code": p.result,
                    "level": level_number(self.level)})
            elif isinstance(p, PanelBusError):  # error frames, bus-off: reported, journaled
                _log.warning("CAN bus error", state=p.state, reason=p.reason, agent="human",
                             level=level_number(self.level))
                self.records.append({"kind": "can_error", "t": now, "state": p.state,
                                     "reason": p.reason})
            elif isinstance(p, PanelConfigured):  # the keypad's SDO set-up, step by step
                self.records.append({"kind": "panel_setup", "t": now, "steps": list(p.steps),
                                     "ok": all(bool(s["ok"]) for s in p.steps)})
            elif isinstance(p, PanelEmergency):  # logged, counted (driver), in the report
                _log.warning("panel emergency", code=f"{p.code:#06x}", register=p.register,
                             description=p.description, agent="human",
                             level=level_number(self.level))
                self.records.append({"kind": "panel_emcy", "t": now, "code": p.code,
                                     "register": p.register, "data": bytes(p.data).hex(),
                                     "description": p.description})
        if self.screen is not None:  # a touch on the screen enters as a panel press does
            for sp in self.screen.take_presses():
                self._presses.append(sp)
                self._out.append(Message(Agent.HUMAN, sp.message, sp.task, now, via="screen"))
        if self.wrists is not None:
            bad = self.wrists.counters.malformed
            if bad != self._wrist_bad:  # a counted, logged, journaled fault of that peer
                self._wrist_bad = bad
                self.records.append({"kind": "peer_fault", "t": now, "peer": "wrist",
                                     "count": bad, "reason": self.wrists.last_malformed})
            for f in self.wrists.poll():
                if self.monitor is not None:
                    self.monitor.feed(f.values, f.t)
        out, self._out = self._out, []
        return out

    def health(self) -> tuple[Health, Health]:
        """The robot's and the panel's readiness for the input image."""
        panel = self.panel.status
        return (Health(self.robot_reason is None, self.robot_reason),
                Health(panel.online, None if panel.online else getattr(panel, "reason", None)))

    def write(self, image: OutputImage) -> None:
        """The scan's output image to the I/O threads at once (no journal in between)."""
        self.release(self.prepare(image))

    @staticmethod
    def release(actions: list[Callable[[], None]]) -> None:
        """Hand a prepared output image to the I/O threads (thread-safe: the journal's
        writer calls it once the scan's records are committed)."""
        for act in actions:
            act()

    def prepare(self, image: OutputImage) -> list[Callable[[], None]]:
        """The scan's output image as the I/O threads' operations, not yet handed over:
        robot operations (each with the CMD_SEQ chosen here and journaled with it), the
        display (its cell state from the cell chart — a robot that cannot work shows as
        fault while the job runs), and a reply frame for each press the charts answered.
        While the journal cannot be written the display shows fault at once (the cell
        state carries no decision: never held behind a commit)."""
        self._io = []
        self._now = image.time
        for c in image.commands:
            if isinstance(c, ShowTask):
                if self.monitor is not None and c.task != self._human_task:
                    if c.task:
                        self.monitor.start(c.task)  # its start on the stream: the 1st frame
                    else:
                        self.monitor.stop()
                self._human_task, self.level = c.task, c.level
            elif isinstance(c, RobotCommand):
                self._command(c)
        state = image.display
        self._state = ("fault" if self.journal_reason
                       or (state == "running" and self.robot_reason) else state)
        self._show()
        for r in image.replies:
            self._reply(r)
        if self.journal_reason and self._released[2] != CellState.FAULT:
            held = self._released
            self._released = (held[0], held[1], CellState.FAULT, held[3], held[4])
            self.panel.show(held[0], level=held[1], cell_state=CellState.FAULT, job=held[3],
                            robot_task=held[4])
        io, self._io = self._io, []
        return io

    def _reply(self, cmd: Answered) -> None:
        """The cell chart's answer to a press goes back as the press's reply frame."""
        m = cmd.answer.message
        if m.source is not Agent.HUMAN:
            return
        for p in self._presses:
            screen = isinstance(p, ScreenPress)
            if screen != (m.via == "screen") or p.message != m.kind:
                continue
            name = p.task if screen else self.by_number.get(p.task)
            if cmd.answer.task is None or m.task is None or name == cmd.answer.task \
                    or name == m.task:
                self._presses.remove(p)
                if screen:
                    a = cmd.answer
                    self._io.append(lambda p=p, a=a: p.answered(
                        "accepted" if a.accepted else "refused", int(a.code), a.reason))
                else:
                    result = ReplyResult[cmd.answer.code.name]
                    self._io.append(lambda p=p, result=result: self.panel.answer(p, result))
                return

    def _show(self) -> None:
        def number(task: str | None) -> int | None:
            return self.cell.tasks[task].number if task and task in self.cell.tasks else None

        level = level_number(self.level) or 0  # the display: 0 for no level
        following = tuple(n for n in (number(t) for t in self.human_next) if n)
        shown = (number(self._human_task), level, _DISPLAY[self._state], self.position,
                 number(self.track.task), following)
        if shown == self._shown:
            return  # the driver refreshes what it shows; only a change is handed over
        self._shown = shown

        def show(shown: tuple[Any, ...] = shown) -> None:
            self._released = shown
            self.panel.show(shown[0], level=shown[1], cell_state=shown[2], job=shown[3],
                            robot_task=shown[4])
            self.panel.set_context(shown[0], shown[4], shown[5])
        self._io.append(show)

    # robot ------------------------------------------------------------------------------
    def _command(self, c: RobotCommand) -> None:
        op = robot_op(c, self.cell, self.track, self.position, self.home_program)
        if op is None:
            return
        if isinstance(op, Execute) and c.task in self._adopted:
            self._adopted.discard(c.task)
            _log.info("robot task adopted, not written again", task=c.task, agent="robot",
                      level=level_number(self.level))
            return
        op = dataclasses.replace(op, seq=self._choose_seq())
        self.records.append({"kind": "robot_command", "t": self._now, "code": c.code,
                             "task": c.task, "level": level_number(self.level),
                             "seq": op.seq,
                             "program": None if isinstance(op, Abort) else op.program,
                             "job": self.position})
        self._io.append(lambda: self.robot.submit([op]))

    def _choose_seq(self) -> int:
        """The next command's CMD_SEQ, chosen in the scan so the journal has it before it is
        written: the driver's `next_seq` (ahead of both numbers the robot holds, DESIGN
        §7.1), and ahead of the last one chosen, which the robot may not show yet (§8)."""
        seq = self.robot.next_seq()
        if self.last_seq and not ur.seq_ahead(seq, self.last_seq):
            seq = ur.next_seq(self.last_seq)
        self.last_seq = seq
        return seq

    def withdraw(self, reason: str) -> None:
        """The cell faulted: a command not yet taken must never start (DESIGN §7.1)."""
        self.robot.submit([Withdraw(reason)])

    def _robot_event(self, e: Any, state: Any) -> None:
        if isinstance(e, CommandWritten):
            self.records.append({"kind": "robot_written", "t": self._now, "seq": e.seq,
                                 "code": e.code, "program": e.program, "job": e.job,
                                 "task": self.track.task})
            return
        # the one mapping of the driver's events to the chart's inputs (both worlds use it)
        self._out += robot_status(e, state, self.track, self._now, self.records, self.level)
