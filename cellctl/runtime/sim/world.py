"""The in-process simulated cell for virtual time: a human and a UR10e driven by a scenario.

The far side of the controller, as a discrete-event world: it takes the output image (panel
display, robot commands) at a scan, and produces what the next scans read (button presses,
robot status changes) at their exact times. Real durations, messages on triggers
(`after_done`, `on_start`, `at`, with `delay`), robot failures and stops come from the
scenario; the simulated monitor reports the human's true progress (plus the scenario's noise).
With wrists enabled, the human also moves its wrists through each task with the motion model
of sim_bus (one perturbed execution of the task's template, lasting the real duration), for
the OE-DTW monitor to follow. It knows nothing of the scheduler — it only does what it is
shown and told.

It is the scan's one world (`ports.cell_ports.CellPorts`) with in-process back-ends: its
robot port runs the one simulated UR10e of sim_bus (the program model the Modbus server
serves: PLAYING/PAUSED/STOPPED, stops, the person at the pendant) behind the real driver
(`drivers.robot_local.LocalRobot`) on this world's virtual clock
(`ports.robot_backends.InProcessRobot`), so `cellctl sim` runs the handshake of DESIGN §7.1
— write order, readiness, withdrawal, fault kinds — and the driver's events reach the charts
through the same robot port as on the buses. Its panel port's back-end (`sim.panel.SimPanel`)
is sim_bus's simulated panel node behind the real panel driver (`drivers.panel_local`) and
the bus back-end's mapping: the simulated human presses keys on the node. The world fires
the scenario's robot events into the model; `next_event` asks the ports and the model when
they next change, so virtual time still skips the scans in which nothing can happen.
"""

from __future__ import annotations

import dataclasses
import heapq
import random
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from cellctl import logs
from cellctl.core.model import Agent, Cell
from cellctl.core.scenario import Scenario, ScenarioEvent
from cellctl.runtime.ports.cell_ports import CellPorts
from cellctl.runtime.ports.panel_port import PanelPort
from cellctl.runtime.ports.robot_backends import InProcessRobot
from cellctl.runtime.ports.robot_port import RobotPort
from cellctl.runtime.sim.panel import SimPanel
from drivers.robot_local import LocalRobot
from sim_bus.human_motion import MotionTrace, Template, execute, make_template
from sim_bus.ur_dashboard_server import DEFAULT_PROGRAM, DashboardServer
from sim_bus.ur_program import RobotProgram
from statecharts.commands import ShowTask

_log = logs.get_logger("cellctl.runtime.sim.world")


@dataclass(frozen=True)
class HumanMotion:
    """The human's wrists on the task in hand: frame times are seconds from `start`."""

    task: str
    start: float
    serial: int  # a new one for every task begun
    execution: MotionTrace


class SimWorld(CellPorts):
    """The simulated human, robot and scenario triggers of one shift, behind the ports."""

    def __init__(self, cell: Cell, scenario: Scenario) -> None:
        self.scenario = scenario
        self.rng = random.Random(scenario.seed)
        self._queue: list[tuple[float, int, Callable[[], None]]] = []
        self._seq = 0
        self._now = 0.0
        self.job: str | None = None
        self.t0 = 0.0
        self._seen_jobs: set[str] = set()
        self._pending: list[ScenarioEvent] = []
        self._serial = 0  # one per job started: an event fires only in its own job
        self.fired: set[int] = set()  # id() of the scenario events that fired
        # the human
        self.h_task: str | None = None
        self.h_start = 0.0
        self.h_dur = 0.0
        self._h_token = 0
        self._wrists: dict[str, Template] | None = None
        self._h_motion: HumanMotion | None = None
        # the robot: the one simulated UR10e (sim_bus's program model, the Modbus server's)
        # behind the real driver over an in-process link, on the world's virtual clock; the
        # world fires the scenario's robot events into it (the model gets none of its own)
        robot = dict(cell.robot or {})
        self.program = RobotProgram(cell, dataclasses.replace(scenario, events=()),
                                    clock=self._clock, poll_s=0.0)  # takes at once
        self.program.listener = self._robot_news
        self.dashboard = DashboardServer(  # Local mode: the person plays on the pendant
            self.program, port=0, loaded=str(robot.get("program") or DEFAULT_PROGRAM),
            local_mode=True)
        self.driver = LocalRobot(self.program, self.dashboard.answer,
                                 program=robot.get("program"), clock=self._clock)
        backend = InProcessRobot(self.driver, self._clock, lambda: self.program.status_at,
                                 lambda: self.program.running, self.program.next_change)
        records: list[dict[str, Any]] = []  # what the wires said (a refused press, …)
        self.human_panel = SimPanel(cell, self._clock, self._show, records)
        super().__init__(cell, RobotPort(cell, backend, records), PanelPort(self.human_panel))

    def _clock(self) -> float:
        return self._now

    # the scheduler of the world ---------------------------------------------------------
    def _at(self, t: float, fn: Callable[[], None]) -> None:
        self._seq += 1
        heapq.heappush(self._queue, (t, self._seq, fn))

    def _next_own(self) -> float | None:
        """The simulated human's (and the scenario's) next event."""
        return self._queue[0][0] if self._queue else None

    def _advance(self, now: float) -> None:
        """Everything that happens up to `now`, in time order."""
        while self._queue and self._queue[0][0] <= now + 1e-9:
            t, _, fn = heapq.heappop(self._queue)
            self._now = t
            fn()
        self._now = now

    def _set_time(self, now: float) -> None:
        self._now = now

    def _press(self, message: str, task: str | None) -> None:
        """The simulated human presses a key on the simulated panel (now)."""
        self.human_panel.press(message, task)

    # jobs and scenario triggers ---------------------------------------------------------
    def start_job(self, job: str, t0: float) -> None:
        """CMD_JOB: the scenario's events of this job's first occurrence become live."""
        super().start_job(job, t0)
        self.job, self.t0 = job, t0
        self._serial += 1
        first = job not in self._seen_jobs
        self._seen_jobs.add(job)
        self._pending = list(self.scenario.events_for(job)) if first else []
        for ev in list(self._pending):
            if ev.when.kind == "at":
                self._pending.remove(ev)
                self._later(t0 + (ev.when.at or 0.0) + ev.delay, ev)

    def _trigger(self, kind: str, task: str, at: float | None = None) -> None:
        """`task` started or ended done (at `at`, default now): its events become due."""
        at = self._now if at is None else at
        for ev in list(self._pending):
            if ev.when.kind == kind and ev.when.task == task:
                self._pending.remove(ev)
                self._later(at + ev.delay, ev)

    def _later(self, t: float, ev: ScenarioEvent) -> None:
        """Fire `ev` at t if its job is still the one running (else it never fires: an
        event of J1 must not act on J2)."""
        serial = self._serial

        def fire() -> None:
            if serial == self._serial:
                self._fire(ev)

        self._at(t, fire)

    def _fire(self, ev: ScenarioEvent) -> None:
        self.fired.add(id(ev))
        _log.info("scenario event", job=self.job, level=None, task=ev.task,
                  agent=ev.source.value, message=ev.message, t=round(self._now, 3))
        if ev.source is Agent.HUMAN:
            self._press(ev.message, ev.task)
        else:
            self.program.step(self._now)  # the model up to the event's moment, then the event
            self.program.apply(ev, self._now)

    # the human --------------------------------------------------------------------------
    def progress(self, task: str) -> float | None:
        """The simulated monitor: the human's true progress on `task`, with the noise."""
        if self.h_task != task or self.h_dur <= 0:
            return None
        p = min(1.0, (self._now - self.h_start) / self.h_dur)
        if self.scenario.progress_noise > 0:
            p += self.rng.gauss(0.0, self.scenario.progress_noise)
        return min(1.0, max(1e-3, p))

    def enable_wrists(self, templates: dict[str, Template]) -> None:
        """Move the wrists through every task from now on (templates per task name)."""
        self._wrists = dict(templates)

    def human_motion(self) -> HumanMotion | None:
        """The wrists' execution of the task in hand (None: no task, or wrists not enabled)."""
        return self._h_motion

    def _show(self, cmd: ShowTask) -> None:
        if cmd.task == self.h_task:
            return
        self._h_token += 1
        self.h_task = cmd.task
        self._h_motion = None
        if cmd.task is None:
            return
        self.h_start = self._now
        self.h_dur = self.scenario.duration(self.cell, cmd.task, Agent.HUMAN)
        if self._wrists is not None:
            tpl = self._wrists.get(cmd.task) or make_template(cmd.task, self.h_dur)
            ex = execute(tpl, self.h_dur, seed=self.scenario.seed * 100_003 + self._h_token)
            self._h_motion = HumanMotion(cmd.task, self.h_start, self._h_token, ex)
        token, task = self._h_token, cmd.task
        self._at(self._now + self.h_dur, lambda: self._human_done(token, task))
        self._trigger("on_start", task)

    def _human_done(self, token: int, task: str) -> None:
        if token != self._h_token:
            return  # the task was taken away before the human finished it
        self._press("done", task)
        self._trigger("after_done", task)

    # the robot: sim_bus's program model behind the real driver -----------------------
    def _robot_news(self, what: str, task: str | None) -> None:
        """The model started a task program or ended it done: the scenario's triggers."""
        if task is not None:
            at = self.program.status_at  # the exact moment (a step may see it later)
            self._trigger("on_start" if what == "started" else "after_done", task, at)
