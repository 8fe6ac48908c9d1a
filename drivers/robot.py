"""The robot driver's face: the handshake of DESIGN §7.1 over an abstract register link.

Like python-can's `BusABC`, the public `start()`, `scan()` and `reconcile()` are templates
around a few internals (`_open`, `_close`, `_read`, `_write`, and the hooks `_before_start`,
`_before_scan`, `_after_scan`); callers see the handshake only through `pending` (a
read-only view) and the events it drains; back-ends: Modbus TCP (`robot_modbus.ModbusRobot`) and an
in-process link to the simulated robot (`robot_local.LocalRobot`). The rules, once:
129–131 first, CMD_SEQ alone after; a new execute/home only when the robot is ready (ACK_SEQ
= CMD_SEQ, not busy, RUNNING, no stop flag, heartbeat fresh, the Dashboard content); an abort
whenever the program plays; a command not taken is withdrawn on a fault, a `withdraw()`, before
a `play`, or when the ready robot leaves it untaken (`robot_handshake`: the rules the handshake
model proves); after every (re)connect 132–136 are read first and a taken command is never
written again; PC_HEARTBEAT carries the scan's beat and PC_WATCHDOG_MS is written on every
connect; one read of 128–139 a poll (mode and flags every other poll and before a send).
A stopped program's task ends aborted at its next start; a paused one resumes. Supervision
runs on the driver's clock (wall rate).
"""

from __future__ import annotations

import dataclasses
import time
from abc import ABC, abstractmethod
from collections.abc import Callable
from typing import TYPE_CHECKING

from cellctl.logs import get_logger
from drivers import robot_handshake as rules
from drivers import robot_resume
from drivers import ur_registers as ur
from drivers.robot_events import (
    CommandLost,
    CommandWritten,
    DashboardAction,
    FaultKind,
    Handshake,
    LinkError,
    Pending,
    Reconciled,
    RobotDisconnected,
    RobotEvent,
    RobotState,
)
from drivers.robot_follow import may_send
from drivers.robot_ops import Abort, Execute, Home, RobotOp, WithdrawUntaken
from drivers.robot_poll import BACKOFF_FIRST_S, HEARTBEAT_STALE_S, connect, poll, set_faults

if TYPE_CHECKING:
    from drivers.ur_supervisor import DashboardSupervisor

__all__ = ["HEARTBEAT_STALE_S", "LinkError", "RobotDriver"]
WATCHDOG_MIN_WALL_S = 1.0  # accelerated runs: a loaded PC's own stalls are wall time


class RobotDriver(ABC):
    """Scan-driven UR10e handshake. Call `await scan()` once per scan cycle."""

    def __init__(self, clock: Callable[[], float] = time.monotonic, name: str = "robot",
                 pc_watchdog_ms: int = 1000, speed: float = 1.0) -> None:
        self.clock = clock
        self.pc_watchdog_ms = pc_watchdog_ms  # written to 139 on every connect (0: off)
        self.speed = speed  # the cell clock's: the script's poll is cell time
        self.decide_wait_s = rules.DECIDE_POLLS * rules.SCRIPT_POLL_S / speed
        self.take_timeout_s = rules.TAKE_TIMEOUT_S
        self.pc_beat: Callable[[], int] | None = None  # the scan's beat; None: our own scans
        self._wrote: dict[int, int] = {}  # what the PC last wrote to 128–131
        self._unsure: dict[int, int] = {}  # ... and the value before, if that write is unsure
        self._contacted = False  # the first read of 128–139 done (the start-up repair)
        self._deciding: rules.Deciding | None = None
        self._write_back: int | None = None  # CMD_SEQ to put back (a withdrawal found taken)
        self._foreign: str | None = None  # another client wrote 128–131: a fault for good
        self._beat_sent: tuple[int | None, float] = (None, float("-inf"))
        self._flags: tuple[int, int, int, int] | None = None  # 258, 260–262 as last read
        self.log = get_logger(f"cellctl.drivers.{name}", agent="robot")
        self.state = RobotState()
        self.connected = False
        self._events: list[RobotEvent] = []
        self._queued: Handshake | None = None  # waiting to be written
        self._inflight: Handshake | None = None  # written, not finished
        self._aborted: Handshake | None = None  # the command an abort in flight stops
        self._hb_value: int | None = None
        self._hb_changed = 0.0
        self._hb_ticks = 0  # heartbeat changes seen since the (re)connect
        self._next_attempt = 0.0
        self._backoff = BACKOFF_FIRST_S
        self._faults: tuple[str, ...] = ("not connected yet",)
        self._kind: FaultKind = "disconnected"
        self._seen_healthy = False
        self._withdraw_reason: str | None = None  # the untaken command on the wire goes back
        self._scans = 0
        self._reported: Handshake | None = None  # the last command reported written
        self.supervisor: DashboardSupervisor | None = None  # the back-end's Dashboard, if any
        self.counters: dict[str, int] = {"reconnects": 0, "link_errors": 0, "writes": 0,
                                         "requests": 0}  # requests: every read and write sent

    # --- back-end internals -------------------------------------------------------------------
    @abstractmethod
    async def _open(self) -> None:
        """Connect the link; raise LinkError (or OSError) when it cannot."""

    @abstractmethod
    async def _close(self) -> None:
        """Drop the link (idempotent)."""

    @abstractmethod
    async def _read(self, addr: int, count: int) -> list[int]:
        """Read holding registers; raise LinkError on any failure."""

    @abstractmethod
    async def _write(self, addr: int, values: list[int]) -> None:
        """Write registers in ONE write-multiple-registers request; raise LinkError."""

    async def _after_connect(self) -> None:
        """Back-end hook after the readback (e.g. check the program plays)."""
        return None

    async def _before_start(self) -> None:
        """Back-end hook: start-up work before the first scan (e.g. the Dashboard's)."""
        return None

    async def _before_scan(self) -> None:
        """Back-end hook at the start of every scan."""
        return None

    def _after_scan(self, state: RobotState) -> None:
        """Back-end hook at the end of every scan, with the state it read."""
        return None

    def _note_stops(self, state: RobotState) -> None:
        """Tell the Dashboard supervisor which stop the registers show."""
        sup = self.supervisor
        if sup is not None and state.connected:
            sup.note_protective_stop(state.protective_stop)
            if state.emergency_stop:
                sup.note_emergency_stop()

    def _extra_faults(self, stopped: bool) -> tuple[str, ...]:
        """Faults known outside the registers (the Dashboard's); `stopped` says whether the
        registers show a stop or a mode other than RUNNING."""
        return self.supervisor.faults if self.supervisor else ()

    def _fault_kind(self, from_registers: FaultKind) -> FaultKind:
        """The fault's kind: a stop flag in the registers is certain; else the Dashboard
        may know more (which stop, a stopped program)."""
        if from_registers != "not_ready" or self.supervisor is None:
            return from_registers
        return self.supervisor.kind() or from_registers

    # --- the controller's side ---------------------------------------------------------------
    async def start(self) -> None:
        """Start-up: the back-end's own checks (bounded), then the first scan. Never hangs on
        a dead robot: the scans go on reconnecting."""
        await self._before_start()
        await self.scan()

    def apply(self, op: RobotOp) -> None:
        """One operation the controller asked for (`robot_ops`)."""
        match op:
            case Execute(program, job, seq):
                self.execute(program, job, seq)
            case Home(program, job, seq):
                self.home(program, job, seq)
            case Abort(job, seq):
                self.abort(job, seq)
            case WithdrawUntaken(reason):
                self.withdraw(reason)

    async def reconcile(self, seq: int | None, program: int, job: int,
                        stopping: Callable[[], bool]) -> Reconciled | None:
        """Crash resume (DESIGN §8), before the scans begin: read the command registers and
        adopt the journal's execute (`seq`, `program`) only if the robot holds exactly it.
        None: asked to stop before the robot answered."""
        return await robot_resume.reconcile(self, seq, program, job, stopping)

    def execute(self, program: int, job: int, seq: int | None = None) -> Handshake:
        """Ask for a task's program; written as soon as the robot is ready. `seq`: the
        CMD_SEQ the runtime chose (`next_seq`) and journaled with the command (DESIGN §8),
        used if it is still ahead of what the robot holds then; else another is chosen and
        reported with `CommandWritten`."""
        return self._queue(Handshake(ur.Command.EXECUTE, program, job, seq=seq))

    def home(self, program: int, job: int, seq: int | None = None) -> Handshake:
        return self._queue(Handshake(ur.Command.HOME, program, job, seq=seq))

    def next_seq(self) -> int:
        """The CMD_SEQ the next command gets if the robot's numbers stay as last read: the
        runtime journals it before the command is written (DESIGN §8)."""
        return ur.seq_after(self.state.cmd_seq, self.state.ack_seq)

    def abort(self, job: int = 0, seq: int | None = None) -> Handshake:
        """Abort whatever runs; written at the next scan, busy or not."""
        program = self._inflight.program if self._inflight else 0
        return self._queue(Handshake(ur.Command.ABORT, program, job, seq=seq))

    def withdraw(self, reason: str) -> list[Handshake]:
        """Give up every execute/home not yet taken (the cell faulted, a `play` is coming):
        a queued one at once, one already written at the next scan (CMD_SEQ written back to
        ACK_SEQ). Each is reported `CommandLost` with `reason`; aborts are kept. Returns the
        commands being withdrawn."""
        out: list[Handshake] = []
        q = self._queued
        if q is not None and q.code != ur.Command.ABORT:
            self._queued = None
            self._lose(q, f"withdrawn before it was written: {reason}")
            out.append(q)
        cmd = self._inflight
        if cmd is not None and cmd.code != ur.Command.ABORT and not cmd.taken:
            if self._deciding is not None:  # already waiting on the polls: lose, not resend
                self._deciding.reason = self._deciding.reason or reason
            else:
                self._withdraw_reason = reason
            out.append(cmd)
        return out

    @property
    def withdrawing(self) -> bool:
        """A withdrawal of a written command is not decided yet."""
        return self._withdraw_reason is not None or self._deciding is not None

    def _queue(self, cmd: Handshake) -> Handshake:
        if self._queued is not None:
            self.log.warning("queued command replaced", old=self._queued.code.name,
                             new=cmd.code.name, program=cmd.program)
            self._queued.history.append("replaced before it was written")
        self._queued = cmd
        return cmd

    @property
    def watchdog_ms(self) -> int:
        """PC_WATCHDOG_MS as written: `[robot] pc_watchdog_ms` (cell time); at --speed > 1
        no less than `WATCHDOG_MIN_WALL_S` of wall time."""
        if not self.pc_watchdog_ms or self.speed <= 1.0:
            return self.pc_watchdog_ms
        return min(0xFFFF, max(self.pc_watchdog_ms,
                               round(WATCHDOG_MIN_WALL_S * 1000 * self.speed)))

    @property
    def program_alive(self) -> bool:
        """The robot program runs: its heartbeat has ticked since the connect and is fresh."""
        return (self.connected and self._hb_ticks > 0
                and self.state.heartbeat_age < HEARTBEAT_STALE_S)

    @property
    def inflight(self) -> Handshake | None:
        """The command on the wire (the caller's own handle, as `execute` returned it)."""
        return self._inflight

    @property
    def queued(self) -> Handshake | None:
        """The command waiting to be written."""
        return self._queued

    @property
    def pending(self) -> Pending:
        """The handshake as callers may see it: queued, on the wire, untaken, withdrawing."""
        cmd = self._inflight
        return Pending(self._queued is not None, cmd is not None,
                       cmd is not None and not cmd.taken, self.withdrawing)

    def adopt(self, cmd: Handshake) -> None:
        """A restarted controller's command already written (its CMD_SEQ from the journal or
        read back): followed as in flight, never written again; the (re)connect readback
        decides whether the robot took it (DESIGN §8 crash resume)."""
        self._inflight = cmd
        cmd.history.append(f"adopted after a controller restart (seq {cmd.seq})")

    async def readback(self) -> list[int]:
        """One look at 128..137 on a connection of its own (before the scans begin)."""
        await self._open()
        try:
            return await self._read(ur.CMD_SEQ, ur.HEARTBEAT - ur.CMD_SEQ + 1)
        finally:
            await self._close()

    def report_actions(self, actions: list[tuple[str, str | None, bool]]) -> None:
        """The Dashboard's actions (command, reply, ok) for the journal."""
        self._events.extend(DashboardAction(c, r, ok) for c, r, ok in actions)

    def drain_events(self) -> list[RobotEvent]:
        out, self._events = self._events, []
        return out

    async def close(self) -> None:
        await self._close()
        self.connected = False

    # --- the scan ----------------------------------------------------------------------------
    async def scan(self) -> RobotState:
        """Read inputs, supervise, write the queued command if allowed; return the state."""
        await self._before_scan()
        state = await self._handshake_scan()
        self._after_scan(state)
        self._report_written()
        return state

    def _report_written(self) -> None:
        """A command newly on the wire (written, or adopted) is reported once, with its seq."""
        cmd = self._inflight
        if cmd is not None and cmd.written and cmd.seq is not None \
                and cmd is not self._reported:
            self._reported = cmd
            self._events.append(CommandWritten(cmd.seq, int(cmd.code), cmd.program, cmd.job))

    async def _handshake_scan(self) -> RobotState:
        now = self.clock()
        self._scans += 1
        if not self.connected and not await self._connect(now):
            self._set_faults(("not connected to the robot",), "disconnected")
            self.state = RobotState(connected=False, faults=self._faults,
                                    fault_kind=self._kind)
            return self.state
        try:
            await self._poll(now)
            await self._beat(now)
            if self._write_back is not None:
                seq, self._write_back = self._write_back, None
                await self._put(ur.CMD_SEQ, [seq])
                self._set_cmd_seq(seq)
            await rules.withdraw_step(self, now)
            if self._inflight is not None:
                rules.take_timeout(self, self._inflight, now)
            await self._send(now)
        except (LinkError, OSError) as e:
            await self._lost(now, f"link error: {e}")
        except (ValueError, TypeError, IndexError, OverflowError) as e:  # a value out of
            self.counters["malformed"] = self.counters.get("malformed", 0) + 1  # contract
            await self._lost(now, f"malformed reply: {type(e).__name__}: {e}")
        return self.state

    async def _connect(self, now: float) -> bool:
        return await connect(self, now)

    def _lose(self, cmd: Handshake, reason: str) -> None:
        """Report `cmd` lost (the caller has taken it out of the queue or the flight)."""
        if cmd is self._inflight:
            self._inflight = None
        cmd.lost = True
        cmd.history.append(reason)
        self._events.append(CommandLost(cmd.seq or 0, cmd.code, cmd.program, reason))
        self.log.warning("robot command lost", seq=cmd.seq, program=cmd.program, reason=reason)

    async def _put(self, addr: int, values: list[int]) -> None:
        """Write to the command registers, remembering what was written (foreign writes)."""
        try:
            await self._write(addr, values)
        except (LinkError, OSError):
            rules.note_written(self, addr, values, landed=False)
            raise
        rules.note_written(self, addr, values, landed=True)

    def _set_cmd_seq(self, seq: int) -> None:
        self.state = dataclasses.replace(self.state, cmd_seq=seq)

    async def _beat(self, now: float) -> None:
        await rules.beat(self, now)

    async def _lost(self, now: float, reason: str) -> None:
        self.counters["link_errors"] += 1
        self.connected = False
        await self._close()
        self._next_attempt = now + self._backoff
        self._events.append(RobotDisconnected(reason))
        self.log.warning("robot link lost", reason=reason)
        self._set_faults((f"connection lost: {reason}",), "disconnected")
        self.state = RobotState(connected=False, faults=self._faults, fault_kind=self._kind)

    async def _poll(self, now: float) -> None:
        await poll(self, now)

    async def _send(self, now: float) -> None:
        cmd = self._queued
        if cmd is None or not may_send(self, cmd):
            return
        seq = rules.choose_seq(self, cmd)  # ahead of both numbers the robot holds (§7.1)
        cmd.seq = seq
        self._queued = None
        if cmd.code == ur.Command.ABORT and self._inflight is not None:
            self._aborted = self._inflight
            self._aborted.history.append(f"abort sent as seq {seq}")
        self._inflight = cmd
        self.counters["writes"] += 1
        self.log.info("robot command", seq=seq, command=cmd.code.name, program=cmd.program,
                      job=cmd.job)
        # 129–131 first, then CMD_SEQ alone: a torn view never pairs the new seq with the
        # previous command (the URScript reads 128, 129–131, 128 again)
        await self._put(ur.CMD_CODE, [int(cmd.code), cmd.program, cmd.job])
        await self._put(ur.CMD_SEQ, [seq])
        cmd.written = True
        cmd.written_at = now
        self._set_cmd_seq(seq)
        self._report_written()  # also when written between the reads (robot_prompt.write_now)

    def _set_faults(self, faults: tuple[str, ...], kind: FaultKind = "not_ready") -> None:
        set_faults(self, faults, kind)
