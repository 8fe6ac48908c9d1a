"""The panel port's bus back-end: the CANopen panel driver (`drivers.panel.PanelDriver`, its
own I/O thread) and the operator screen's touches, which enter as panel presses do.

Only memory moves here: the driver's queue is read, its display and reply frames are handed
over as actions the I/O side runs once the scan's records are committed. Every panel event
the journal keeps (lost, online, a refused press, bus errors, the keypad's set-up, EMCY) is a
record; a press waits here for the cell chart's answer, which goes back as its reply frame.
"""

from __future__ import annotations

from typing import Any

from cellctl import logs
from cellctl.core.levels import level_number
from cellctl.core.model import Agent, Cell
from cellctl.core.scheduler.execution import Message
from cellctl.runtime.ports.base import Health
from cellctl.runtime.ports.events import PanelHealth
from cellctl.runtime.ports.panel_port import IO, PanelBackend, PanelDisplay, PanelEvent
from cellctl.runtime.ports.screen_press import ScreenPress
from drivers.panel import ButtonPress, PanelDriver
from drivers.panel_codec import CellState, ReplyResult
from drivers.panel_contract import message_of
from drivers.panel_events import (
    PanelAnswered,
    PanelBusError,
    PanelConfigured,
    PanelEmergency,
    PanelLost,
    PanelOnline,
)
from statecharts.commands import Answered, ShowTask

_log = logs.get_logger("cellctl.runtime.ports.panel_bus")
_DISPLAY = {"idle": CellState.IDLE, "running": CellState.RUNNING, "paused": CellState.PAUSED,
            "fault": CellState.FAULT, "planning": CellState.PLANNING, "rest": CellState.REST}


class BusPanel(PanelBackend):
    """The panel driver (and the screen) behind the panel port."""

    def __init__(self, cell: Cell, driver: PanelDriver, records: list[dict[str, Any]], *,
                 stamp_received: bool = False) -> None:
        self.cell = cell
        self.driver = driver
        self.records = records
        # in-process the driver runs on the scan's own clock: a press is then stamped when the
        # driver received it (the moment it happened), not when a scan read it
        self.stamp_received = stamp_received
        self.by_number = {t.number: t.name for t in cell.tasks.values()}
        self.screen: Any = None  # the operator screen (runtime/faces/screen.py): its presses
        self.level: int | None = None  # for the logs
        self.online = False
        self._presses: list[ButtonPress | ScreenPress] = []  # waiting for the answer
        self._shown: tuple[Any, ...] | None = None
        self._released: tuple[Any, ...] = (None, 0, CellState.IDLE, 0, None)  # on the panel

    def poll(self, now: float) -> list[PanelEvent]:
        out: list[PanelEvent] = []
        for p in self.driver.poll():
            if isinstance(p, ButtonPress):
                self._presses.append(p)
                out.append(Message(Agent.HUMAN, p.message, self.by_number.get(p.task),
                                   p.received if self.stamp_received else now))
            elif isinstance(p, PanelLost):
                self.online = False
                self.records.append({"kind": "panel_lost", "t": now, "reason": p.reason})
                out.append(PanelHealth(now, False, p.reason))
            elif isinstance(p, PanelOnline):
                self.online = True
                self.records.append({"kind": "panel_online", "t": now})
                out.append(PanelHealth(now, True))
            elif isinstance(p, PanelAnswered):  # refused by the driver: a message all the same
                self.records.append({
                    "kind": "reply", "t": now, "msg_time": now, "source": "human",
                    "message": message_of(p.command),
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
                out.append(Message(Agent.HUMAN, sp.message, sp.task, now, via="screen"))
        return out

    def show_task(self, cmd: ShowTask) -> IO | None:
        self.level = cmd.level  # the level of the records and logs from here on
        return None

    def health(self) -> Health:
        st = self.driver.status
        return Health(st.online, None if st.online else st.reason)

    def answer(self, reply: Answered) -> IO | None:
        """The cell chart's answer to a press goes back as the press's reply frame."""
        m = reply.answer.message
        if m.source is not Agent.HUMAN:
            return None
        for p in self._presses:
            screen = isinstance(p, ScreenPress)
            if screen != (m.via == "screen") or p.message != m.kind:
                continue
            name = p.task if screen else self.by_number.get(p.task)
            if reply.answer.task is None or m.task is None or name == reply.answer.task \
                    or name == m.task:
                self._presses.remove(p)
                a = reply.answer
                if isinstance(p, ScreenPress):
                    return lambda p=p, a=a: p.answered(
                        "accepted" if a.accepted else "refused", int(a.code), a.reason)
                result = ReplyResult[a.code.name]
                return lambda p=p, result=result: self.driver.answer(p, result)
        return None

    def show(self, display: PanelDisplay) -> IO | None:
        """The display as the panel's numbers; only a change is handed over (the driver
        refreshes what it shows). While the journal cannot be written the display shows
        fault at once (the cell state carries no decision: never held behind a commit)."""
        def number(task: str | None) -> int | None:
            return self.cell.tasks[task].number if task and task in self.cell.tasks else None

        following = tuple(n for n in (number(t) for t in display.following) if n)
        shown = (number(display.human_task), level_number(display.level) or 0,
                 _DISPLAY[display.state], display.position, number(display.robot_task),
                 following)
        act: IO | None = None
        if shown != self._shown:
            self._shown = shown

            def act(shown: tuple[Any, ...] = shown) -> None:
                self._released = shown
                self.driver.show(shown[0], level=shown[1], cell_state=shown[2], job=shown[3],
                                 robot_task=shown[4])
                self.driver.set_context(shown[0], shown[4], shown[5])
        if display.journal_fault and self._released[2] != CellState.FAULT:
            held = self._released
            self._released = (held[0], held[1], CellState.FAULT, held[3], held[4])
            self.driver.show(held[0], level=held[1], cell_state=CellState.FAULT, job=held[3],
                             robot_task=held[4])
        return act
