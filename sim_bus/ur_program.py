"""The simulated robot program: the robot side of the handshake of DESIGN §7.1, as the URScript
program `drivers/cellctl_handshake.script` runs it on a real UR10e, and UR's own program and
safety states around it.

It is a pure state machine over a register image, stepped with a clock, so the Modbus server
can step it on every request and from a background task. It knows only the contracts: the
register map, the cell file (program numbers, nominal robot times) and the scenario (real
durations, failures, stops) — never the controller's driver. Where a real UR10e is stricter
than a kind simulator would be, this one is as strict (the real device is the reference):

- the program takes a command as the script does, on its poll (`POLL_S`, cell time), never
  inside the Modbus write, and sees a client's write only `write_delay_s` after it: CMD_SEQ
  ahead of its floor (the last seq taken; at start-up the later of ACK_SEQ and CMD_SEQ, so a
  program that starts takes nothing written before it started, and a CMD_SEQ written back by
  a withdrawal is never new), then 129–131, then CMD_SEQ again unchanged; with `torn_writes`
  a multi-register write reaches it register by register, a poll between each;
- the PC watchdog: PC_HEARTBEAT (138) unchanged for PC_WATCHDOG_MS (139, cell time; 0 off)
  stops the task in hand (aborted, FAULT 5) and nothing is taken until it moves again;
- program state PLAYING / PAUSED / STOPPED as `programState` says, changing a moment
  (`STATE_DELAY_S`) after `play`, `pause`, `stop`; a paused program keeps its task and resumes
  it on `play`; a stopped one writes nothing (STATUS left busy) and its next start turns the
  busy STATUS into aborted (ACK_SEQ kept, so nothing is taken twice);
- a protective stop pauses the program and stays PAUSED until `play`, even once unlocked;
  `unlock protective stop` is refused within 5 s of the stop; a safeguard stop pauses it too;
  an emergency stop stops it and powers the arm off: after the release the arm is in POWER_OFF
  until `power on` and `brake release`;
- a scenario's `clears` is the moment the person at the robot clears the stop on the pendant
  (unlock, reset the safeguard, release the e-stop); with `operator_plays` that person also
  powers on, releases the brakes and presses play, as a cell without `autoplay` needs;
- an abort with no task running is taken (ACK_SEQ) but leaves a finished task's status as it
  is: a task that ended done just before the abort came stays done.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from cellctl.core.model import Agent, Cell
from cellctl.core.scenario import NOMINAL, Scenario, ScenarioEvent
from cellctl.logs import get_logger
from drivers import ur_registers as ur
from sim_bus.ur_states import UrStates, pose_registers

log = get_logger("cellctl.sim_bus.robot", agent="robot")

POLL_S = 0.02  # the script's command poll (cell time)
STATUS_NAMES = {ur.Status.DONE: "done", ur.Status.FAILED: "failed", ur.Status.ABORTED: "aborted"}
FINISHED = frozenset(int(s) for s in STATUS_NAMES)


@dataclass
class Run:
    """One program run: what `--log` records."""

    seq: int
    program: int
    task: str | None
    job: str | None
    started: float  # clock seconds
    duration: float  # real seconds
    wall_start: float
    elapsed: float = 0.0
    fail_at: float | None = None  # elapsed seconds at which the run fails
    fault: int = 0


@dataclass
class _Pending:
    event: ScenarioEvent
    due: float | None = None  # clock seconds; None until triggered
    fired: bool = False


class RobotProgram(UrStates):
    """The simulated UR program (the handshake script) on UR's program and safety states."""

    def __init__(self, cell: Cell, scenario: Scenario = NOMINAL, speed: float = 1.0,
                 log_path: str | Path | None = None,
                 clock: Callable[[], float] = time.monotonic, torn_writes: bool = False,
                 operator_plays: bool = True, poll_s: float = POLL_S,
                 write_delay_s: float = 0.0) -> None:
        if speed <= 0:
            raise ValueError("speed must be > 0")
        super().__init__(clock, operator_plays, speed)
        self.poll_s = poll_s  # 0: every step polls (the in-process world's instant robot)
        self.write_delay_s = write_delay_s  # a client's write reaches the script this late
        self.cell = cell
        self.scenario = scenario
        self.speed = speed
        self.torn_writes = torn_writes
        self.log_path = Path(log_path) if log_path else None
        robot = dict(cell.robot or {})
        self.home_program = ur.home_program(robot)
        self.home_time = ur.home_time(robot)
        # a task without a program number runs as its task number (the cell file's rule)
        self.programs = {t.robot.program or t.number: t.name for t in cell.tasks.values()
                         if t.robot.able}
        self.run: Run | None = None
        self.runs: list[dict[str, object]] = []
        self.job_started: dict[str, float] = {}
        self._floor = 0  # nothing at or behind this CMD_SEQ is new (ur.seq_ahead)
        # what the script sees of 128..139: a client's write lands here `write_delay_s` late
        self.view = {a: 0 for a in range(ur.CMD_SEQ, ur.CMD_SEQ + ur.POLL_COUNT)}
        self._inbox: list[tuple[float, int, int]] = []
        self._next_poll = clock()
        self._pc_beat = (0, clock())  # PC_HEARTBEAT as last seen, and since when
        self._pc_limit = 0  # PC_WATCHDOG_MS as last seen (a new limit counts from now)
        self.pc_lost = False  # the watchdog fired: nothing is taken until the PC beats again
        self._pending = [_Pending(e) for e in scenario.events if e.source is Agent.ROBOT]
        self._fail_next: ScenarioEvent | None = None
        # told ("started" | "done", task) as a task program starts and ends done: the
        # in-process world's scenario triggers (on_start, after_done) follow the model
        self.listener: Callable[[str, str | None], None] | None = None
        self.status_at = clock()
        self._last = clock()
        self._hb_acc = 0.0
        self._update_pose()

    def set_clock(self, clock: Callable[[], float]) -> None:
        """Run on another clock from now on (tests that set the time by hand)."""
        self.clock = clock
        now = clock()
        self._last = self._next_poll = self.status_at = now
        self._pc_beat = (self._pc_beat[0], now)

    # --- the PC's side -----------------------------------------------------------------------
    def write(self, addr: int, values: list[int]) -> None:
        """A Modbus client wrote `values` at `addr` (general-purpose registers only): the
        registers hold them at once, the script sees them `write_delay_s` later, on its next
        poll. With torn writes the script polls between the registers of one request."""
        now = self.clock()
        self.step(now)
        due = now + self.write_delay_s / self.speed
        for i, v in enumerate(values):
            a = addr + i
            if ur.GP_FIRST <= a <= ur.GP_LAST:
                self.regs[a] = int(v) & 0xFFFF
                if a in self.view:
                    self._inbox.append((due, a, self.regs[a]))
            if self.torn_writes:
                self._deliver(float("inf"))
                if self.running:
                    self._take_command(now)
        self.step(now)

    def _deliver(self, now: float) -> None:
        """The client's writes due by `now` reach the script's view."""
        if not self._inbox:
            return
        keep = []
        for due, a, v in self._inbox:
            if due <= now:
                self.view[a] = v
            else:
                keep.append((due, a, v))
        self._inbox = keep

    def read(self, addr: int, count: int) -> list[int]:
        self.step()
        return [self.regs.get(a, 0) for a in range(addr, addr + count)]

    # --- the robot's side --------------------------------------------------------------------
    def step(self, now: float | None = None) -> None:
        """Advance the simulated world to `now`."""
        now = self.clock() if now is None else now
        dt = max(0.0, now - self._last)
        self._last = now
        self._deliver(now)
        if self.running:  # the time up to now ran for the program as it was (a play or a
            self._run_for(now, dt)  # stop due now acts from now: none of dt is lost or won)
        self._due_actions(now)
        self._fire_events(now)
        if not self.running:
            return
        self._watchdog(now)
        if now >= self._next_poll:
            self._next_poll = now + self.poll_s / self.speed if self.poll_s else now
            self._take_command(now)
        self._update_pose()

    def _watchdog(self, now: float) -> None:
        """The script's watch on the PC (§7.1): PC_HEARTBEAT still for PC_WATCHDOG_MS."""
        beat, since = self._pc_beat
        limit_ms = self.view[ur.PC_WATCHDOG_MS]
        if self.view[ur.PC_HEARTBEAT] != beat or limit_ms != self._pc_limit:
            self._pc_beat, self._pc_limit = (self.view[ur.PC_HEARTBEAT], now), limit_ms
            if self.pc_lost:
                self.pc_lost = False
                log.info("PC heartbeat moves again: commands are taken again")
            return
        limit = limit_ms / 1000.0 / self.speed
        if not limit or now - since < limit or self.pc_lost:
            return
        self.pc_lost = True
        log.warning("PC lost: its heartbeat stalled", stalled_s=round(now - since, 3),
                    task=self.run.task if self.run else None)
        if self.run is not None:  # kill the task thread, stopj: aborted, FAULT 5
            self._finish(ur.Status.ABORTED, now, ur.Fault.PC_LOST)

    def _run_for(self, now: float, dt: float) -> None:
        self._hb_acc += dt
        if self._hb_acc >= 0.01 or dt == 0.0:
            self.regs[ur.HEARTBEAT] = (self.regs[ur.HEARTBEAT] + 1) & 0xFFFF
            self._hb_acc = 0.0
        if self.run is not None:
            self._advance(now, dt)

    def _take_command(self, now: float) -> None:
        """The script's poll: read 128, then 129–131, then 128 again; take it only if 128
        is ahead of the floor and did not change (one poll sees one view, so the re-read
        agrees here; a torn write is what the script sees between two registers)."""
        v = self.view
        seq = v[ur.CMD_SEQ]
        if self.pc_lost or not ur.seq_ahead(seq, self._floor):
            return
        code = v[ur.CMD_CODE]
        if self.run is not None and code != ur.Command.ABORT:
            return  # busy: only an abort is taken now; the PC waits for not-busy anyway
        if v[ur.CMD_SEQ] != seq:
            return
        self._floor = seq
        program, position = v[ur.CMD_PROGRAM], v[ur.CMD_JOB]
        self.regs[ur.ACK_SEQ] = seq
        job = self._job_name(position)
        if job is not None:
            self.job_started.setdefault(job, now)
        if code == ur.Command.ABORT:
            if self.run is not None:
                self._finish(ur.Status.ABORTED, now)
            elif self.regs[ur.STATUS] not in FINISHED:  # nothing ever ran: say aborted
                self._status(ur.Status.ABORTED, program, ur.Fault.NONE)
            return  # else the finished task keeps its status; ACK_SEQ says the abort is taken
        if code == ur.Command.HOME:
            self._start(seq, self.home_program, None, job, self.home_time, now)
            return
        if code != ur.Command.EXECUTE:
            self._status(ur.Status.FAILED, program, ur.Fault.BAD_COMMAND)
            self.regs[ur.PROGRESS] = 0
            log.warning("bad command code", code=code, seq=seq)
            return
        task = self.programs.get(program)
        if task is None and program != self.home_program:
            self._status(ur.Status.FAILED, program, ur.Fault.UNKNOWN_PROGRAM)
            self.regs[ur.PROGRESS] = 0
            log.warning("unknown program", program=program, seq=seq, job=job)
            return
        if task is None:
            self._start(seq, program, None, job, self.home_time, now)
            return
        self._start(seq, program, task, job,
                    self.scenario.duration(self.cell, task, Agent.ROBOT), now)

    def _start(self, seq: int, program: int, task: str | None, job: str | None,
               nominal: float, now: float) -> None:
        self.run = Run(seq=seq, program=program, task=task, job=job, started=now,
                       duration=nominal / self.speed, wall_start=time.time())
        self._status(ur.Status.BUSY, program, ur.Fault.NONE)
        self.regs[ur.PROGRESS] = 0
        log.info("program started", seq=seq, program=program, task=task, job=job)
        if self._fail_next is not None and self._matches(self._fail_next, task, job):
            self._arm_fail(self._fail_next, 0.0)
            self._fail_next = None
        if self.listener is not None:
            self.listener("started", task)
        for p in self._pending:
            if (not p.fired and p.due is None and p.event.when.kind == "on_start"
                    and p.event.when.task == task and p.event.job == job):
                p.due = now + p.event.delay / self.speed

    def _advance(self, now: float, dt: float) -> None:
        run = self.run
        assert run is not None
        run.elapsed += dt
        # the moment it ended, though the step that sees it may come later
        if run.fail_at is not None and run.elapsed >= run.fail_at:
            self._finish(ur.Status.FAILED, now - (run.elapsed - run.fail_at), run.fault)
            return
        if run.elapsed >= run.duration:
            self.regs[ur.PROGRESS] = 100
            self._finish(ur.Status.DONE, now - (run.elapsed - run.duration))
            return
        self.regs[ur.PROGRESS] = min(99, int(100 * run.elapsed / run.duration))

    def _finish(self, status: ur.Status, now: float, fault: int = 0) -> None:
        run = self._end_run(status, fault)
        self._status(status, run.program, fault, at=now)
        if status is ur.Status.DONE and self.listener is not None:
            self.listener("done", run.task)
        if status is ur.Status.DONE and run.task is not None:
            for p in self._pending:
                if (not p.fired and p.due is None and p.event.when.kind == "after_done"
                        and p.event.when.task == run.task and p.event.job == run.job):
                    p.due = now + p.event.delay / self.speed

    # --- UrStates' hooks: what a stop and a start do to the script ----------------------------
    def _cut(self, why: str) -> None:
        """The program stops under the task: nothing is written (STATUS stays busy); the
        run is logged as what the program will report when it next starts."""
        if self.run is not None:
            self._end_run(ur.Status.ABORTED, 0, cut=why)

    def _started(self) -> None:
        """The script's start-up: its floor is the later of ACK_SEQ and CMD_SEQ (it takes
        nothing written before it started), a STATUS left busy by a stop becomes aborted."""
        self._deliver(float("inf"))  # what a client wrote while it did not run has landed
        self._floor = ur.later_seq(self.regs[ur.ACK_SEQ], self.view[ur.CMD_SEQ])
        self._pc_beat = (self.view[ur.PC_HEARTBEAT], self.clock())
        self.pc_lost = False
        if self.regs[ur.STATUS] == ur.Status.BUSY:
            self._status(ur.Status.ABORTED, self.regs[ur.STATUS_PROGRAM], ur.Fault.NONE)
            log.info("program started: the task cut last time is aborted",
                     program=self.regs[ur.STATUS_PROGRAM], seq=self.regs[ur.ACK_SEQ])

    def _sync_clock(self) -> None:
        self._last = self.clock()  # a paused program does not run the time it was paused
        self._pc_beat = (self._pc_beat[0], self._last)  # nor does its watchdog

    def _end_run(self, status: ur.Status, fault: int, cut: str | None = None) -> Run:
        run = self.run
        assert run is not None
        self.run = None
        record = {"seq": run.seq, "program": run.program, "job": run.job, "start": run.wall_start,
                  "end": time.time(), "status": STATUS_NAMES[status]}
        self.runs.append(record)
        log.info("program ended", seq=run.seq, program=run.program, task=run.task,
                 job=run.job, status=STATUS_NAMES[status], fault=fault, cut_by=cut)
        if self.log_path is not None:
            with self.log_path.open("a", encoding="utf-8") as f:
                f.write(json.dumps(record) + "\n")
        return run

    def _status(self, status: int, program: int, fault: int, at: float | None = None) -> None:
        self.status_at = self.clock() if at is None else at  # when STATUS last changed
        self.regs[ur.STATUS] = int(status)
        self.regs[ur.STATUS_PROGRAM] = program
        self.regs[ur.FAULT] = int(fault)

    # --- scenario events ---------------------------------------------------------------------
    def _fire_events(self, now: float) -> None:
        for p in self._pending:
            if p.fired:
                continue
            e = p.event
            if p.due is None and e.when.kind == "at" and e.job in self.job_started:
                p.due = self.job_started[e.job] + ((e.when.at or 0.0) + e.delay) / self.speed
            if p.due is not None and now >= p.due:
                p.fired = True
                self._fire(p, now)

    def _fire(self, p: _Pending, now: float) -> None:
        self.apply(p.event, now)

    def apply(self, e: ScenarioEvent, now: float) -> None:
        """A robot event of the scenario happens now: the task in hand (else the next one
        that matches) fails, or a safety stop (cleared `clears` later by the person)."""
        log.info("scenario event", message=e.message, task=e.task, job=e.job)
        if e.message == "fail":
            if self.run is not None and self._matches(e, self.run.task, self.run.job):
                self._arm_fail(e, self.run.elapsed)
            else:
                self._fail_next = e
            return
        clears = None if e.clears is None else now + e.clears / self.speed
        self.safety_stop(e.message, now, clears)

    def next_change(self) -> float | None:
        """When the model next changes by itself (a run's end or failure, a delayed state
        change, the person at the pendant, a scenario event due): virtual time skips to it."""
        times = [t for t, _, _ in self._actions]
        times += [p.due for p in self._pending if not p.fired and p.due is not None]
        run = self.run
        if run is not None and self.running:
            end = run.duration if run.fail_at is None else min(run.duration, run.fail_at)
            times.append(self._last + max(0.0, end - run.elapsed))
        return min(times) if times else None

    @staticmethod
    def _matches(e: ScenarioEvent, task: str | None, job: str | None) -> bool:
        """The event is for this task (any, if it names none) of its own job only."""
        return (e.task is None or e.task == task) and (e.job is None or e.job == job)

    def _arm_fail(self, e: ScenarioEvent, at_elapsed: float) -> None:
        assert self.run is not None
        self.run.fail_at = at_elapsed
        self.run.fault = e.fault

    # --- helpers -----------------------------------------------------------------------------
    def _job_name(self, position: int) -> str | None:
        if 1 <= position <= len(self.cell.shift):
            return self.cell.shift[position - 1]
        return None

    def _update_pose(self) -> None:
        pose_registers(self.regs, self.regs[ur.PROGRESS] if self.run else None)
