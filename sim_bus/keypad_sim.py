"""The simulated operator at a stock keypad (`cellctl sim-panel --profile keypad`).

The keypad has no display, so the person reads the operator screen — through the same feed
the page uses (`GET /state`, DESIGN §12) — works on the task it shows for its scenario
duration, presses DONE (a key goes down, and up a moment later), and reads the answer off
the key's LED as a person would: blue (no answer) → press again; red → refused. The
scenario's DELEGATE steps to the task with `next_task` first when it is not the current one;
its REASSIGN waits for the robot to be on that task. The node is canopen's LocalNode from
the keypad's EDS (sim_bus/keypad_node.py); this module knows the cell file, the scenario,
the screen's JSON and the EDS — never the controller's code.
"""

from __future__ import annotations

import json
import threading
import time
import urllib.request
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import can

from cellctl.core.model import Agent, Cell
from cellctl.core.scenario import NOMINAL, Scenario, ScenarioEvent
from cellctl.logs import get_logger
from drivers.panel_contract import DEFAULT_KEYS
from sim_bus.keypad_node import EDS, KeypadNode
from sim_bus.panel_operator import NodeBus, Trigger, arm, run_operator
from sim_bus.panel_sim import OnWork

log = get_logger("cellctl.sim_bus.keypad", agent="human")

HOLD_S = 0.08  # a key is held this long (wall seconds)
GAP_S = 0.15  # between two presses of a sequence
ANSWER_WATCH_S = 1.6  # the LED is watched this long after a press
DONE_RETRY_S = 2.0  # the screen still shows a finished task: DONE again
FEED_EVERY_S = 0.03



class ScreenFeed:
    """The screen's state, polled on a thread of its own (the page's own feed)."""

    def __init__(self, url: str) -> None:
        self.url = url.rstrip("/") + "/state"
        self.state: dict[str, Any] | None = None
        self.errors = 0
        self._stop = threading.Event()
        self._t = threading.Thread(target=self._run, name="screen-feed", daemon=True)
        self._t.start()

    def _run(self) -> None:
        while not self._stop.wait(FEED_EVERY_S):
            try:
                with urllib.request.urlopen(self.url, timeout=1.0) as r:  # noqa: S310
                    self.state = json.loads(r.read())
            except (OSError, ValueError):
                self.errors += 1

    def close(self) -> None:
        self._stop.set()
        self._t.join(2.0)


@dataclass
class _Work:
    job: str
    task: str
    end: float


@dataclass
class KeyLog:
    presses: list[tuple[float, str, str | None]] = field(default_factory=list)  # t, role, task
    retries: int = 0
    refused: int = 0
    worked: list[tuple[str, str, float, float]] = field(default_factory=list)


class KeypadOperator:
    def __init__(self, cell: Cell, bus_factory: Callable[[], can.BusABC], screen_url: str,
                 scenario: Scenario = NOMINAL, speed: float = 1.0, node: int | None = None,
                 eds: Path = EDS, keys: Mapping[str, int] | None = None,
                 on_work: OnWork | None = None,
                 clock: Callable[[], float] = time.monotonic) -> None:
        panel = cell.panel or {}
        self.cell, self.scenario, self.speed, self.clock = cell, scenario, speed, clock
        self.keys = dict(keys or panel.get("keys") or DEFAULT_KEYS)
        self.node_id = node or int(panel.get("node_id", 0x15))
        self.link = NodeBus(bus_factory, log, "keypad", lambda now: self.node.boot(now),
                            warn=False)
        self.node = KeypadNode(self.node_id, self.link.send, eds)
        self.feed = ScreenFeed(screen_url)
        self.on_work = on_work
        self.log = KeyLog()
        self._work: _Work | None = None
        self._finished: dict[tuple[str, str], float] = {}
        self._plan: list[tuple[float, int, bool]] = []  # (at, key, down)
        self._watch: tuple[int, float, str, str | None] | None = None  # key, until, role, task
        self._job_start: dict[str, float] = {}
        self._triggers = [Trigger(e) for e in scenario.events if e.source is Agent.HUMAN]
        self._waiting: list[tuple[ScenarioEvent, float]] = []

    def close(self) -> None:
        self.feed.close()
        self.link.close()

    # the loop step --------------------------------------------------------------------------
    def poll(self, now: float | None = None) -> None:
        now = self.clock() if now is None else now
        if not self.link.ensure(now):
            return
        self.link.drain(lambda msg: self.node.receive(msg, now))
        if self.link.bus is None:
            return
        self.node.step(now)
        self._keys(now)
        self._answer(now)
        if self.node.operational and self.feed.state is not None:
            self._operate(self.feed.state, now)

    def _keys(self, now: float) -> None:
        while self._plan and self._plan[0][0] <= now:
            _, key, down = self._plan.pop(0)
            self.node.key(key, down)

    def press(self, role: str, task: str | None, now: float, after: float = 0.0) -> None:
        """A key pressed (down, then up a moment later), `after` seconds from now."""
        key = self.keys[role]
        at = max([now + after] + [t + GAP_S for t, _, _ in self._plan])
        self._plan += [(at, key, True), (at + HOLD_S, key, False)]
        self.log.presses.append((at, role, task))
        log.info("key press", role=role, key=key, task=task)
        if role in ("done", "delegate", "reassign"):
            self._watch = (key, at + ANSWER_WATCH_S, role, task)

    def _answer(self, now: float) -> None:
        """The LED of the key just pressed: blue is no answer (press again), red refused."""
        if self._watch is None:
            return
        key, until, role, task = self._watch
        colour = self.node.colour(key)
        if colour == "blue":
            self._watch = None
            self.log.retries += 1
            log.info("no answer: pressing again", role=role, task=task)
            self.press(role, task, now, after=0.3)
        elif colour == "red":
            self._watch = None
            self.log.refused += 1
            log.info("refused", role=role, task=task)
        elif now >= until:
            self._watch = None

    # the person -----------------------------------------------------------------------------
    def _operate(self, s: Mapping[str, Any], now: float) -> None:
        job, human = s.get("job"), (s.get("human") or {}).get("task")
        robot = (s.get("robot") or {}).get("task")
        if job and job not in self._job_start:
            self._job_start[job] = now
        w = self._work
        if w is not None and (human != w.task or job != w.job):
            log.info("task taken away", task=w.task, job=w.job)
            self._work = w = None
        if w is not None and now >= w.end:
            self._work = None
            self._finished[(w.job, w.task)] = now
            self.log.worked.append((w.job, w.task, w.end, now))
            self.press("done", w.task, now)
            self._arm("after_done", w.task, w.job, now)
        elif w is None and human and job:
            key = (job, human)
            if key in self._finished:
                if now - self._finished[key] >= DONE_RETRY_S and not self._plan:
                    self._finished[key] = now
                    self.press("done", human, now)
            elif human in self.cell.tasks:
                dur = self.scenario.duration(self.cell, human, Agent.HUMAN) / self.speed
                self._work = _Work(job, human, now + dur)
                log.info("working", task=human, job=job, duration=dur)
                if self.on_work is not None:
                    self.on_work(human, now, dur)
                self._arm("on_start", human, job, now)
        if robot and job:
            self._arm("on_start", robot, job, now)
        self._fire(s, now)

    def _arm(self, kind: str, task: str, job: str, now: float) -> None:
        arm(self._triggers, kind, task, job, now, self.speed)

    def _fire(self, s: Mapping[str, Any], now: float) -> None:
        for t in self._triggers:
            e = t.event
            if t.fired:
                continue
            if t.due is None and e.when.kind == "at" and e.job in self._job_start:
                t.due = self._job_start[e.job] + ((e.when.at or 0.0) + e.delay) / self.speed
            if t.due is None or now < t.due or self._plan:
                continue
            if s.get("job") != e.job:  # its job is over: a person would not press it now
                t.fired = True
                log.info("scenario message not sent: its job is over", job=e.job,
                         message=e.message, task=e.task)
                continue
            human = (s.get("human") or {}).get("task")
            following = list((s.get("human") or {}).get("next") or [])
            if e.message == "reassign":
                if e.task and (s.get("robot") or {}).get("task") != e.task:
                    continue  # the keypad reassigns the robot's current task: wait for it
                t.fired = True
                self.press("reassign", e.task, now)
            else:
                choices = ([human] if human else []) + [x for x in following if x != human]
                if e.task and e.task not in choices:
                    continue
                t.fired = True
                for _ in range(choices.index(e.task) if e.task else 0):
                    self.press("next_task", None, now)
                self.press("delegate", e.task, now)


run_keypad = run_operator  # the loop every simulated operator steps in
