"""The simulated operator at the push-button panel (the `cellctl sim-panel` command).

It is the panel node of DESIGN §7.2 — a CiA 301 node (sim_bus/panel_node.py: boot-up,
pre-operational until NMT start, its own heartbeat, SDO server, EMCY) — plus the person
pressing its keys, who works only while the node is operational. The person follows the
display, works on the task shown for its scenario duration, presses DONE when finished
(again, if the display still shows a task it has finished, as a person would after a
controller restart), and presses DELEGATE/REASSIGN as the scenario's human events say. A
reboot of the panel (`reboot_every_s`, for tests) loses the display, not the person's work.
It knows only the contracts — the DBC codec, the cell file and the scenario — and opens its
own bus, so it cannot share a bug with the controller's driver.

Limits of what an operator can see: `on_start` triggers fire for tasks the display shows
(the human's), and `at` counts from the first display of the job.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import can

from cellctl.core.model import Agent, Cell
from cellctl.core.scenario import NOMINAL, Scenario
from cellctl.logs import get_logger
from drivers.panel_codec import (
    ButtonCommand,
    Display,
    Leds,
    NodeState,
    PanelCodec,
)
from sim_bus.panel_node import PanelNode
from sim_bus.panel_operator import (
    NodeBus,
    Trigger,
    UnknownInterface,
    arm,
    check_interface,
    open_panel_bus,
    panel_bus_options,
    run_operator,
)

__all__ = ["OnWork", "OperatorLog", "Press", "SimOperator", "UnknownInterface",
           "check_interface", "open_panel_bus", "panel_bus_options", "run_operator"]

log = get_logger("cellctl.sim_bus.panel", agent="human")

NO_ANSWER = 5  # reply result 5: the controller did not answer in time (DESIGN §12)
DONE_RETRY_S = 1.0  # the display still shows a finished task: press DONE again after this
PRESS_AGAIN_S = 1.0  # a DELEGATE/REASSIGN with no answer: pressed again after this
PRESS_TRIES = 3  # ... at most this many times in all, as a person would
CONTROLLER_SILENT_S = 1.0  # no controller heartbeat for this long: reopen the bus
OnWork = Callable[[str, float, float], None]  # (task, start, duration) in clock seconds


@dataclass
class Press:
    time: float
    command: ButtonCommand
    task: int
    seq: int
    reply: int | None = None
    tries: int = 1  # this message pressed so many times (a press again counts on)
    again: bool = False  # pressed again already (this one is not)


@dataclass
class _Work:
    job: int
    task: int
    name: str
    start: float
    end: float


@dataclass
class OperatorLog:
    presses: list[Press] = field(default_factory=list)
    worked: list[tuple[int, str, float, float]] = field(default_factory=list)  # job, task, s, e
    reboots: int = 0


class SimOperator:
    """Step with `poll()` from a loop (every ~10 ms)."""

    def __init__(self, cell: Cell, bus_factory: Callable[[], can.BusABC],
                 scenario: Scenario = NOMINAL, speed: float = 1.0, node: int | None = None,
                 clock: Callable[[], float] = time.monotonic, on_work: OnWork | None = None,
                 done_retry_s: float = DONE_RETRY_S,
                 reboot_every_s: float | None = None) -> None:
        panel = cell.panel or {}
        self.cell = cell
        self.scenario = scenario
        self.speed = speed
        self.codec = PanelCodec(node or int(panel.get("node_id", 0x15)),
                                int(panel.get("controller_node", 0x01)))
        self.clock = clock
        self.on_work = on_work
        self.done_retry_s = done_retry_s
        self.link = NodeBus(bus_factory, log, "panel", self._opened)
        self.node = PanelNode(self.codec, self.link.send)
        self.reboot_every_s = reboot_every_s
        self._next_reboot: float | None = None
        self.log = OperatorLog()
        self._work: _Work | None = None
        self._finished: dict[tuple[int, int], float] = {}  # (job, task) -> last DONE press
        self._job_start: dict[int, float] = {}
        self._triggers = [Trigger(e) for e in scenario.events if e.source is Agent.HUMAN]
        self._last_ctrl: float | None = None
        self._opened_at = 0.0

    # --- bus ----------------------------------------------------------------------------------
    def _opened(self, now: float) -> None:
        self._opened_at = now
        self._last_ctrl = None
        if self._next_reboot is None:  # power-on: the boot-up message on the new bus
            self.node.boot(now)
            self._next_reboot = now + self.reboot_every_s if self.reboot_every_s else -1.0

    @property
    def bus(self) -> can.BusABC | None:
        return self.link.bus

    # --- what the node shows -------------------------------------------------------------------
    @property
    def state(self) -> int:
        return self.node.state

    @property
    def display(self) -> Display:
        return self.node.display or Display(task=0)

    @property
    def leds(self) -> Leds:
        return self.node.leds

    def reboot(self, now: float | None = None) -> None:
        """Power-cycle the panel (the person goes on with the task in hand)."""
        now = self.clock() if now is None else now
        self.log.reboots += 1
        log.info("panel rebooting", node=self.codec.node)
        self.node.reboot(now)

    def close(self) -> None:
        self.link.close()

    # --- the loop step -------------------------------------------------------------------------
    def poll(self, now: float | None = None) -> None:
        now = self.clock() if now is None else now
        if not self.link.ensure(now):
            return
        if self.link.drain(lambda msg: self._receive(msg, now)):
            self._replies()  # (only after a full step's worth of frames: as it always was)
        if self.bus is None:
            return
        silent_since = self._last_ctrl if self._last_ctrl is not None else self._opened_at
        if now - silent_since >= CONTROLLER_SILENT_S:
            self.link.drop("controller silent: reopening the bus")
            return
        if self._next_reboot is not None and 0 <= self._next_reboot <= now:
            self._next_reboot = now + (self.reboot_every_s or 0.0)
            self.reboot(now)
        self.node.step(now)
        self._operate(now)

    def _receive(self, msg: can.Message, now: float) -> None:
        if msg.arbitration_id == self.codec.controller_heartbeat_id:
            self._last_ctrl = now
        self.node.receive(msg, now)

    def _replies(self) -> None:
        for r in self.node.replies:
            for p in reversed(self.log.presses):
                if p.seq == r.seq and p.reply is None:
                    p.reply = r.result
                    break
        self.node.replies.clear()

    # --- the person -----------------------------------------------------------------------------
    def press(self, command: ButtonCommand, task: int, now: float | None = None) -> Press:
        now = self.clock() if now is None else now
        operational = self.node.operational
        b = self.node.press(command, task)
        p = Press(now, command, task, b.seq)
        self.log.presses.append(p)
        log.info("press", command=command.name, task=task, seq=b.seq, job=self.display.job)
        if not operational:
            log.info("key pressed while the panel is not operational", seq=b.seq)
        return p

    def _operate(self, now: float) -> None:
        if self.state != NodeState.OPERATIONAL or self.node.display is None:
            return  # a panel just (re)booted shows nothing until the controller re-sends
        d = self.node.display
        if d.job and d.job not in self._job_start:
            self._job_start[d.job] = now
        w = self._work
        if w is not None and (d.task != w.task or d.job != w.job):
            log.info("task taken away", task=w.name, job=w.job)
            self._work = w = None
        if w is not None and now >= w.end:
            self._done(w, now)
            w = None
        if w is None and d.task:
            key = (d.job, d.task)
            if key in self._finished:
                if now - self._finished[key] >= self.done_retry_s:
                    self._finished[key] = now
                    self.press(ButtonCommand.DONE, d.task, now)
            else:
                self._start(d, now)
        self._fire(now)

    def _start(self, d: Display, now: float) -> None:
        task = self.cell.task_by_number(d.task)
        if task is None or not task.human.able:
            return
        dur = self.scenario.duration(self.cell, task.name, Agent.HUMAN) / self.speed
        self._work = _Work(d.job, d.task, task.name, now, now + dur)
        log.info("working", task=task.name, job=d.job, duration=dur)
        if self.on_work is not None:
            try:
                self.on_work(task.name, now, dur)
            except Exception as e:  # noqa: BLE001 - a broken hook must not stop the operator
                log.warning("on_work hook failed", reason=str(e))
        self._arm("on_start", task.name, d.job, now)

    def _done(self, w: _Work, now: float) -> None:
        self._work = None
        self._finished[(w.job, w.task)] = now
        self.log.worked.append((w.job, w.name, w.start, now))
        self.press(ButtonCommand.DONE, w.task, now)
        self._arm("after_done", w.name, w.job, now)

    def _job_name(self, job: int) -> str | None:
        return self.cell.shift[job - 1] if 1 <= job <= len(self.cell.shift) else None

    def _arm(self, kind: str, task: str, job: int, now: float) -> None:
        arm(self._triggers, kind, task, self._job_name(job), now, self.speed)

    def _fire(self, now: float) -> None:
        for t in self._triggers:
            if t.fired:
                continue
            e = t.event
            if t.due is None and e.when.kind == "at":
                pos = next((j for j in self._job_start if self._job_name(j) == e.job), None)
                if pos is not None:
                    t.due = self._job_start[pos] + ((e.when.at or 0.0) + e.delay) / self.speed
            if t.due is not None and now >= t.due:
                t.fired = True
                number = self.cell.tasks[e.task].number if e.task else 0
                cmd = ButtonCommand.DELEGATE if e.message == "delegate" else ButtonCommand.REASSIGN
                self.press(cmd, number, now)
        self._press_again(now)

    def _press_again(self, now: float) -> None:
        """A message pressed with nothing lit in answer (the controller down, a frame lost,
        "no answer") is pressed again after a second, at most three times in all; DONE has
        its own rule (the display still shows the task)."""
        for p in list(self.log.presses[-8:]):
            if (p.command is ButtonCommand.DONE or p.again or p.tries >= PRESS_TRIES
                    or (p.reply is not None and p.reply != NO_ANSWER)
                    or now - p.time < PRESS_AGAIN_S):
                continue
            p.again = True
            log.info("no answer: pressing again", command=p.command.name, task=p.task,
                     tries=p.tries + 1)
            self.press(p.command, p.task, now).tries = p.tries + 1
