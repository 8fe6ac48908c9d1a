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

import socket
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import can

from cellctl.core.model import Agent, Cell
from cellctl.core.scenario import NOMINAL, Scenario, ScenarioEvent
from cellctl.logs import get_logger
from drivers.panel_codec import (
    ButtonCommand,
    Display,
    Leds,
    NodeState,
    PanelCodec,
)
from drivers.panel_contract import DRIVER_KEYS
from sim_bus.panel_node import PanelNode

log = get_logger("cellctl.sim_bus.panel", agent="human")

NO_ANSWER = 5  # reply result 5: the controller did not answer in time (DESIGN §12)
DONE_RETRY_S = 1.0  # the display still shows a finished task: press DONE again after this
PRESS_AGAIN_S = 1.0  # a DELEGATE/REASSIGN with no answer: pressed again after this
PRESS_TRIES = 3  # ... at most this many times in all, as a person would
CONTROLLER_SILENT_S = 1.0  # no controller heartbeat for this long: reopen the bus
REOPEN_S = 0.5
WARN_EVERY_S = 5.0  # "bus not available" is a warning at most this often while retrying
OnWork = Callable[[str, float, float], None]  # (task, start, duration) in clock seconds


def panel_bus_options(panel: Mapping[str, Any], **overrides: Any) -> dict[str, Any]:
    """can.Bus options from a `[panel]` table, overridden by command-line options."""
    opts = {k: v for k, v in panel.items() if k not in DRIVER_KEYS}
    opts.update({k: v for k, v in overrides.items() if v is not None})
    opts.setdefault("interface", "socketcand")
    opts.setdefault("channel", "can0")
    return opts


class UnknownInterface(ValueError):
    """No python-can interface of that name: retrying cannot help."""


def check_interface(opts: Mapping[str, Any]) -> None:
    """Refuse an interface python-can does not know (it would fail the same way forever)."""
    name = opts.get("interface")
    if name not in can.interfaces.VALID_INTERFACES:
        known = ", ".join(sorted(can.interfaces.VALID_INTERFACES))
        raise UnknownInterface(f"unknown python-can interface {name!r} (known: {known})")


def open_panel_bus(opts: Mapping[str, Any]) -> can.BusABC:
    """Open the bus; a socketcand hub is probed first (python-can would retry for 10 s)."""
    check_interface(opts)
    o = dict(opts)
    if o.get("interface") == "socketcand":
        o["port"] = int(o.get("port", 29536))
        with socket.create_connection((o.get("host", "127.0.0.1"), o["port"]), timeout=0.2):
            pass
    return can.Bus(**o)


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
class _Trigger:
    event: ScenarioEvent
    due: float | None = None
    fired: bool = False


@dataclass
class OperatorLog:
    presses: list[Press] = field(default_factory=list)
    worked: list[tuple[int, str, float, float]] = field(default_factory=list)  # job, task, s, e
    reopens: int = 0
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
        self.factory = bus_factory
        self.clock = clock
        self.on_work = on_work
        self.done_retry_s = done_retry_s
        self.bus: can.BusABC | None = None
        self.node = PanelNode(self.codec, self._send_raw)
        self.reboot_every_s = reboot_every_s
        self._next_reboot: float | None = None
        self._now = clock()
        self.log = OperatorLog()
        self._work: _Work | None = None
        self._finished: dict[tuple[int, int], float] = {}  # (job, task) -> last DONE press
        self._job_start: dict[int, float] = {}
        self._triggers = [_Trigger(e) for e in scenario.events if e.source is Agent.HUMAN]
        self._next_open = 0.0
        self._last_ctrl: float | None = None
        self._opened_at = 0.0
        self._open_failures = 0
        self._warned_at: float | None = None

    # --- bus ----------------------------------------------------------------------------------
    def _ensure_bus(self, now: float) -> bool:
        if self.bus is not None:
            return True
        if now < self._next_open:
            return False
        try:
            self.bus = self.factory()
        except UnknownInterface:
            raise
        except Exception as e:  # noqa: BLE001 - python-can raises many kinds; retry later
            self._next_open = now + REOPEN_S
            self._open_failures += 1
            if self._warned_at is None or now - self._warned_at >= WARN_EVERY_S:
                self._warned_at = now
                log.warning("panel bus not available, retrying", reason=str(e),
                            attempts=self._open_failures, retry_every_s=REOPEN_S)
            return False
        if self._open_failures:
            log.info("panel bus open", after_attempts=self._open_failures + 1)
        self._open_failures, self._warned_at = 0, None
        self._opened_at = now
        self._last_ctrl = None
        if self._next_reboot is None:  # power-on: the boot-up message on the new bus
            self.node.boot(now)
            self._next_reboot = now + self.reboot_every_s if self.reboot_every_s else -1.0
        return True

    def _drop(self, now: float, reason: str) -> None:
        if self.bus is not None:
            try:
                self.bus.shutdown()
            except Exception:  # noqa: BLE001, S110 - a dead bus may not close cleanly
                pass
        self.bus = None
        self.log.reopens += 1
        self._next_open = now + REOPEN_S
        log.warning("panel bus dropped", reason=reason)

    def _send_raw(self, arb: int, data: bytes) -> None:
        """The node's every frame (heartbeat, boot-up, SDO, EMCY, buttons)."""
        if self.bus is None:
            return
        try:
            self.bus.send(can.Message(arbitration_id=arb, data=data, is_extended_id=False))
        except Exception as e:  # noqa: BLE001 - BrokenPipeError from socketcand, CanError
            self._drop(self._now, f"send failed: {type(e).__name__}: {e}")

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
        if self.bus is not None:
            self.bus.shutdown()
            self.bus = None

    # --- the loop step -------------------------------------------------------------------------
    def poll(self, now: float | None = None) -> None:
        now = self.clock() if now is None else now
        self._now = now
        if not self._ensure_bus(now):
            return
        self._receive(now)
        if self.bus is None:
            return
        silent_since = self._last_ctrl if self._last_ctrl is not None else self._opened_at
        if now - silent_since >= CONTROLLER_SILENT_S:
            self._drop(now, "controller silent: reopening the bus")
            return
        if self._next_reboot is not None and 0 <= self._next_reboot <= now:
            self._next_reboot = now + (self.reboot_every_s or 0.0)
            self.reboot(now)
        self.node.step(now)
        self._operate(now)

    def _receive(self, now: float) -> None:
        for _ in range(2000):
            if self.bus is None:
                return
            try:
                msg = self.bus.recv(timeout=0)
            except Exception as e:  # noqa: BLE001 - parse error or dead socket
                self._drop(now, f"receive failed: {e}")
                return
            if msg is None:
                return
            if msg.arbitration_id == self.codec.controller_heartbeat_id:
                self._last_ctrl = now
            self.node.receive(msg, now)
        self._replies()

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
        name = self._job_name(job)
        for t in self._triggers:
            e = t.event
            if (not t.fired and t.due is None and e.job == name and e.when.kind == kind
                    and e.when.task == task):
                t.due = now + e.delay / self.speed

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


def run_operator(op: SimOperator, period_s: float = 0.01,
                 stop: Callable[[], bool] = lambda: False) -> None:
    """Step the operator to absolute deadlines until `stop()` says so."""
    deadline = time.monotonic()
    try:
        while not stop():
            op.poll()
            deadline += period_s
            delay = deadline - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            else:
                deadline = time.monotonic()
    finally:
        op.close()
