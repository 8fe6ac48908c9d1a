"""The PLC-style scan cycle: read inputs into an image, step the charts, write the outputs.

Each scan: the world's events up to the scan time become the input image (panel presses, robot
status), the scan-clock timers are checked, the monitor is asked for the human's remaining time;
the charts are stepped in a fixed order — human, then robot, then cell — and the cell's
directives reach the agent charts within the same scan; the agents' commands are the output
image. Between scans the runner sleeps to the next absolute deadline; on a virtual clock it
jumps straight to the scan at which something can happen next (a world event or a timer), and
scans every period only while Reschedule is live (the estimate may grow on any scan).
"""

from __future__ import annotations

import math
import threading
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

from cellctl import logs
from cellctl.core.levels import level_number
from cellctl.core.model import Agent, Cell, Planner
from cellctl.core.monitoring.monitor import HumanMonitor
from cellctl.core.scheduler import execution as ex_
from cellctl.core.scheduler.dynamic import ScanInputs
from cellctl.core.scheduler.reschedule import robot_remaining
from cellctl.runtime.ports.events import ROBOT_STATUS, PanelHealth
from cellctl.runtime.ports.planner_port import InlinePlanning, PlannerPort, Planning
from cellctl.runtime.ports.plant import PlantRequest
from cellctl.runtime.scan.clock import Clock, WakeableClock
from cellctl.runtime.scan.directives import direct
from cellctl.runtime.scan.image import Health, InputEvent, InputImage, OutputImage, ScanSnapshot
from cellctl.runtime.scan.inputs import InputReader, StopTime, robot_status
from cellctl.runtime.scan.timers import ScanTimers
from drivers import ur_registers as ur
from statecharts.base import ChartError
from statecharts.cell import CellChart
from statecharts.commands import (
    Answered,
    CellFault,
    Directive,
    JobStarted,
    Notify,
    PlanJob,
    RobotCommand,
    ShiftEnded,
    ShowTask,
    TaskEnded,
    TaskStarted,
)
from statecharts.human import HumanChart
from statecharts.robot import HOME, RobotChart

ROBOT_TIMER = "robot_task"
_log = logs.get_logger("cellctl.runtime.scan.loop")


class World(Protocol):
    """The cell's ports (`ports.cell_ports.CellPorts`, whatever their back-ends). `read` and
    `write` only move values in memory: the wires are served by I/O threads (DESIGN §8)."""

    def read(self, now: float) -> Sequence[InputEvent]: ...
    def health(self) -> tuple[Health, Health]: ...
    def write(self, image: OutputImage) -> None: ...
    def next_event(self) -> float | None: ...
    def start_job(self, job: str, t0: float) -> None: ...
    def withdraw(self, reason: str) -> None: ...


SNAPSHOTS = 200  # the last scans kept with their images (journaled on a fault)
LATENESS_SAMPLES = 10_000  # the last scans' lateness kept for the jitter figure


@dataclass
class ScanStats:
    scans: int = 0
    overruns: int = 0
    skipped: int = 0  # virtual time: scans jumped over because nothing could happen
    woken: int = 0  # real clocks: scans begun before their deadline by a human's press
    # real clocks: how late each scan began after its deadline, cell seconds (bounded)
    lateness: deque[float] = field(default_factory=lambda: deque(maxlen=LATENESS_SAMPLES))


@dataclass
class _Trail:
    observers: list[Callable[[Any, int | None], None]] = field(default_factory=list)

    def __call__(self, cmd: Any, level: int | None) -> None:
        for o in self.observers:
            o(cmd, level)


class ScanRunner:
    """Runs one shift: the three charts against a world, on an injected clock."""

    def __init__(self, cell: Cell, world: World, clock: Clock, planner: Planner | Planning,
                 monitor: HumanMonitor, *, reschedule: bool = True,
                 max_time_s: float | None = None, start_at: float = 0.0) -> None:
        self.cell, self.world, self.clock = cell, world, clock
        self.planning: Planning = (InlinePlanning(planner) if callable(planner)
                                   else planner)
        self.planner = PlannerPort(cell, self.planning)  # the finished Plan comes in
        self.monitor = monitor
        self.start_at = start_at  # a resumed shift's cell time at the first scan
        # called with the scan time once the scan's records are complete and before its
        # output image goes out (the journal commits there: DESIGN §8)
        self.before_output: list[Callable[[float], None]] = []
        # called with the scan time before the inputs are frozen (the journal's health)
        self.before_scan: list[Callable[[float], None]] = []
        # where the output image goes (default: the world at once; the controller hands it
        # to the journal's writer, which releases it once the scan's records are committed)
        self.emit: Callable[[OutputImage, Callable[[], None]], None] | None = None
        self.stopping: str | None = None  # SIGTERM: "finish" | "abort" (DESIGN §8)
        self.stopped = False
        self.period = cell.scan_period_ms / 1000.0
        # set by an I/O thread when a human's press is queued: on a real clock the scan then
        # begins at once (at most once a period) instead of at its deadline (DESIGN §9)
        self.wake = threading.Event()
        self.human = HumanChart()
        self.robot = RobotChart()
        self.cellchart = CellChart(cell, reschedule=reschedule)
        self.timers = ScanTimers()
        self.trail = _Trail()
        self.stats = ScanStats()
        self.finished = False
        self.now = 0.0
        self.max_time_s = max_time_s
        robot = cell.robot or {}
        self.timeout_factor = float(robot.get("timeout_factor", 2.0))
        self.timeout_margin = float(robot.get("timeout_margin_s", 5.0))
        self.home_time = ur.home_time(robot)
        self._started: dict[Agent, tuple[str, float]] = {}
        self._carry: list[Any] = []
        self._pending_out: list[Any] = []
        self.inputs = InputReader()  # the ports' events, typed, whatever the ports do
        self.stops = StopTime()  # the robot's time held by stops in its task in hand
        self._input: InputImage | None = None
        self._replies: list[Any] = []
        self.snapshots: deque[ScanSnapshot] = deque(maxlen=SNAPSHOTS)
        # the plant's face (DESIGN §8): requests enter the input image from `inbox`, the
        # desk decides them, their answers go out after the scan's records are committed
        self.inbox: Any = None  # PlantInbox
        self.desk: Any = None  # PlantDesk
        self._answers: list[tuple[Any, Any]] = []
        self.serve = False  # a shift's end does not end the loop: the plant may start another
        self.estimate: tuple[str, float] | None = None  # the human's task, remaining s
        self.robot_left = 0.0  # the robot's task in hand: remaining s

    # the loop ---------------------------------------------------------------------------
    def run(self, begin: Callable[[], None] | None = None) -> None:
        """Scan until the shift ends (or a stop completes); `begin` replaces the charts'
        start (a resume puts them where the journal left them)."""
        k = math.ceil(self.start_at / self.period - 1e-9)
        self._set_now(self.start_at)
        self.human.begin()
        self.robot.begin()
        self._input = InputImage(self.start_at)  # the start: no inputs yet, outputs given
        if begin is None:
            self.cellchart.begin()
        else:
            begin()
        self._drain(self.start_at)
        wakeable = isinstance(self.clock, WakeableClock) and not self.clock.virtual
        woken = False  # this period has had its press-woken scan
        while not self.finished:
            deadline = k * self.cell.scan_period_ms / 1000.0
            if wakeable and not woken:
                if self.clock.sleep_until_woken(deadline, self.wake):
                    woken = True
                    self.stats.woken += 1
                    self._scan_now(self.clock.now())
                    self.finished = self.finished or self.stopped
                    continue  # the period's own scan still comes at its deadline
            else:
                self.clock.sleep_until(deadline)
            woken = False
            late = self.clock.now() - deadline
            if not self.clock.virtual:
                self.stats.lateness.append(late)
            if not self.clock.virtual and late > self.period:
                self.stats.overruns += 1
                k += int(late / self.period)
                continue
            self._scan_now(deadline)
            if self.finished:
                break
            k = self._next_scan(k)

    def _scan_now(self, now: float) -> None:
        """One scan; a press queued from here on wakes the next (it may miss this one's read)."""
        self.wake.clear()
        self.scan(now)

    def _next_scan(self, k: int) -> int:
        if self.stopped:
            self.finished = True
            return k
        if self.cellchart.live or not self.clock.virtual or (
                self.inbox is not None and self.inbox.pending()):
            nxt = k + 1  # on a real clock inputs come off the wires: scan every period
        else:
            times = [t for t in (self.world.next_event(), self.timers.next_deadline(),
                                 self.cellchart.wake_at) if t is not None]
            if not times:
                self._stall("nothing more can happen (a stop that never clears, or a lost task)")
                return k
            nxt = max(k + 1, math.ceil(min(times) / self.period - 1e-9))
        if self.max_time_s is not None and nxt * self.period > self.max_time_s:
            self._stall(f"the shift ran past {self.max_time_s:g} s")
            return k
        self.stats.skipped += nxt - k - 1
        return nxt

    def _stall(self, why: str) -> None:
        self.cellchart.fail(reason=f"stalled: {why}")
        self._drain(self.now)
        self.finished = True

    def _set_now(self, now: float) -> None:
        self.now = now
        for c in (self.human, self.robot, self.cellchart):
            c.now = now

    # one scan ---------------------------------------------------------------------------
    def scan(self, now: float) -> None:
        self.stats.scans += 1
        self._set_now(now)
        for hook in self.before_scan:
            hook(now)
        image = self._freeze(now)
        self._input = image
        events = image.events
        for e in events:  # the panel's health first: it decides what a level may start
            if isinstance(e, PanelHealth):
                self.cellchart.panel(online=e.online, reason=e.reason)
        for e in events:  # human first, then robot (the fixed order of the scan)
            if isinstance(e, ex_.Message) and e.source is Agent.HUMAN:
                self.human.press(kind=e.kind, task=e.task, time=e.time, via=e.via)
        for e in events:
            if isinstance(e, ROBOT_STATUS):
                self.stops.note(e)
                robot_status(self.robot, self.timers, ROBOT_TIMER, e)
        for e in events:  # the plant's requests, after the cell's own inputs
            if isinstance(e, PlantRequest) and self.desk is not None and e.claim():
                call = self.desk.handle(e)
                self.trail(call, self._level())
                self._answers.append((e, call))
        if image.plan is not None:
            self.cellchart.planned(plan=image.plan)
        self._stop_step()
        if ROBOT_TIMER in image.timers:
            _log.warning("robot task timeout", job=self.cellchart.job,
                         level=level_number(self._level()), task=self.robot.task, agent="robot")
            self.robot.timeout()
        notes = self._carry + self._take(self.human) + self._take(self.robot)
        self._carry = []
        self.cellchart.scan(inputs=self._inputs(now, notes))
        self._drain(now)

    def _freeze(self, now: float) -> InputImage:
        """The input image: everything this scan may look at, read once, then frozen."""
        events = self.inputs.events(self.world, now)
        if self.inbox is not None:
            events += tuple(self.inbox.take())
        robot, panel = self.inputs.health(self.world)
        timers = (ROBOT_TIMER,) if self.timers.expired(ROBOT_TIMER, now) else ()
        plans = self.planner.poll(now)
        return InputImage(now, events, plans[0] if plans else None, robot, panel, timers)

    def _inputs(self, now: float, notes: list[ex_.Message]) -> ScanInputs:
        est = None
        h = self._started.get(Agent.HUMAN)
        if self.human.is_working() and h is not None:
            task, start = h
            nominal = self.cell.tasks[task].time(Agent.HUMAN)
            est = (task, self.monitor.remaining(task, nominal, now - start))
        rem = 0.0
        r = self._started.get(Agent.ROBOT)
        if r is not None and not self.robot.ready:
            task, start = r
            nominal = self.home_time if task == HOME else self.cell.tasks[task].time(Agent.ROBOT)
            stopped = self.stops.stopped or not self.robot.moving
            rem = robot_remaining(nominal, now - start - self.stops.held, stopped=stopped)
        self.estimate, self.robot_left = est, rem
        return ScanInputs(messages=tuple(notes), robot_ready=self.robot.ready,
                          human_estimate=est, robot_remaining=rem,
                          robot_held=self.stops.held if r is not None else 0.0)

    def _level(self) -> int | None:
        return self.cellchart.level

    def started(self, agent: Agent) -> tuple[str, float] | None:
        """The agent's task in hand (or last) and when it started, cell seconds."""
        return self._started.get(agent)

    def _take(self, chart: Any) -> list[ex_.Message]:
        """Drain an agent chart: messages go to the cell chart, the rest out and to the trail."""
        notes = []
        for c in chart.drain():
            if isinstance(c, Notify):
                notes.append(c.message)
            else:
                self._output(c)
        return notes

    def _output(self, c: Any) -> None:
        if isinstance(c, TaskStarted):
            self._started[c.agent] = (c.task, c.time)
            if c.agent is Agent.ROBOT:
                self.stops.held = 0.0  # stop time within this task (its motion is paused)
            if c.agent is Agent.ROBOT and c.task != HOME:
                nominal = self.cell.tasks[c.task].time(Agent.ROBOT)
                self.timers.arm(ROBOT_TIMER, c.time,
                                self.timeout_factor * nominal + self.timeout_margin)
        elif isinstance(c, TaskEnded) and c.agent is Agent.ROBOT:
            self.timers.cancel(ROBOT_TIMER)
        elif isinstance(c, TaskEnded) and c.outcome == "done":  # the human's: the pace learns
            h = self._started.get(Agent.HUMAN)
            if h is not None and h[0] == c.task:
                self.monitor.task_done(c.task, self.cell.tasks[c.task].time(Agent.HUMAN),
                                       c.time - h[1])
        elif isinstance(c, ChartError):
            self.cellchart.fail(reason=str(c))
        self.trail(c, self._level())
        if isinstance(c, RobotCommand | ShowTask):
            self._pending_out.append(c)

    def _drain(self, now: float) -> None:
        """Settle the scan: the cell's commands, the directives, then the output image."""
        for _ in range(1000):
            cmds = self.cellchart.drain()
            if not cmds:
                break
            for c in cmds:
                self._cell_command(c, now)
            self._carry += self._take(self.human) + self._take(self.robot)
        self._carry += self._take(self.human) + self._take(self.robot)
        out = OutputImage(now, tuple(self._pending_out), self.cellchart.display,
                          tuple(self._replies))
        self._pending_out, self._replies = [], []
        answers, self._answers = self._answers, []
        for hook in self.before_output:
            hook(now)

        def answer() -> None:  # once committed: the plant hears the answer then
            for req, call in answers:
                req.reply(call.status, call.reason)
        if self.emit is not None:  # the journal's writer releases both once committed
            self.emit(out, answer)
        else:
            answer()
            self.world.write(out)
        if self._input is not None:
            self.snapshots.append(ScanSnapshot(self._input, out, self._states(),
                                               self.cellchart.waiting(), self._ignored()))

    def _cell_command(self, c: Any, now: float) -> None:
        if isinstance(c, PlanJob):
            self.trail(c, None)
            self.planner.apply(c)
            for plan in self.planner.poll(now):  # inline planning: the plan in the same scan
                self.cellchart.planned(plan=plan)
            return
        if isinstance(c, JobStarted):
            self.world.start_job(c.job, now)
            for chart in (self.human, self.robot):
                chart.job = c.job
        if isinstance(c, Directive):
            direct(self.human, self.robot, self.cellchart.level, c.action)
            return
        if isinstance(c, ShiftEnded | CellFault) and not self.serve:
            self.finished = True
        if isinstance(c, CellFault):
            self.world.withdraw(c.reason)
        if isinstance(c, ChartError):
            self.cellchart.fail(reason=str(c))
        if isinstance(c, Answered):
            self._replies.append(c)
        self.trail(c, self._level())

    def _states(self) -> dict[str, str]:
        return {"human": self.human.state, "robot": self.robot.state,
                "cell": self.cellchart.state}

    def _ignored(self) -> dict[str, dict[str, int]]:
        """Each chart's ignored triggers so far (only the charts that ignored any)."""
        charts = {"human": self.human, "robot": self.robot, "cell": self.cellchart}
        return {n: dict(c.ignored) for n, c in charts.items() if c.ignored}

    # SIGTERM -------------------------------------------------------------------------------
    def request_stop(self, mode: str) -> None:
        """Stop after the robot is safe: "finish" its task in hand, or "abort" and home; the
        human's task stays open for the next start to confirm (DESIGN §8)."""
        if self.stopping is None:
            self.stopping = mode if mode in ("finish", "abort") else "finish"
            _log.info("stopping", mode=self.stopping, job=self.cellchart.job,
                      level=level_number(self._level()), task=self.robot.task, agent="robot")

    def _stop_step(self) -> None:
        if self.stopping is None or self.stopped:
            return
        self.cellchart.hold_for_stop()
        if self.stopping == "abort" and self.robot.is_executing(allow_substates=True):
            self.robot.abort(why="stop")
        if self.robot.safe:
            self.stopped = True
