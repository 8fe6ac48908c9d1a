"""What the robot driver reports to the controller: its state image and its events.

Plain dataclasses, so the statecharts can take them as events without knowing Modbus. Every
fault carries the reason in words, because an operator has to be told why the cell stopped.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from drivers.ur_registers import Command, Status


class LinkError(Exception):
    """The register link failed (connection lost, timeout, exception response)."""


@dataclass(frozen=True)
class RobotState:
    """The robot's input image, read every scan."""

    connected: bool = False
    mode: int | None = None
    power_on: bool = False
    protective_stop: bool = False
    emergency_stop: bool = False
    heartbeat: int = 0
    heartbeat_age: float = 0.0  # seconds since HEARTBEAT last changed (driver clock)
    cmd_seq: int = 0  # CMD_SEQ as read back (the last command written by any PC)
    ack_seq: int = 0
    status: int = Status.IDLE
    status_program: int = 0
    progress: int = 0
    fault_code: int = 0
    faults: tuple[str, ...] = ()  # why the robot cannot work now; empty = healthy
    fault_kind: str = ""  # FaultKind of `faults` ("" when healthy)
    joints_mrad: tuple[int, ...] = ()
    tcp: tuple[int, ...] = ()  # x, y, z (0.1 mm, signed), rx, ry, rz (mrad)

    @property
    def ok(self) -> bool:
        return self.connected and not self.faults

    @property
    def busy(self) -> bool:
        return self.status == Status.BUSY

    @property
    def ready(self) -> bool:
        """A new execute/home may be sent: the last command is taken and nothing runs."""
        return self.ok and self.ack_seq == self.cmd_seq and not self.busy


@dataclass
class Handshake:
    """One command the controller asked for, followed through the Modbus handshake (DESIGN
    §7.1) until the robot has finished it. Not the robot chart's `RobotCommand` (what the
    chart asks for): the poller turns one of those into one of these."""

    code: Command
    program: int
    job: int
    seq: int | None = None  # CMD_SEQ, given when written
    written: bool = False  # the write request was answered
    taken: bool = False  # ACK_SEQ == seq seen
    finished: bool = False
    lost: bool = False
    outcome: Status | None = None
    fault: int = 0
    written_at: float | None = None  # driver clock when CMD_SEQ was written
    history: list[str] = field(default_factory=list)


# What kind of stop a fault is (DESIGN §7.1: from `safetystatus`/`programState`, never guessed).
# A paused program (protective stop, safeguard stop, pendant pause) keeps its task: `play`
# resumes it. A stopped one (emergency stop, program stopped) has lost it.
FaultKind = Literal["protective_stop", "safeguard_stop", "paused", "emergency_stop",
                    "program_stopped", "disconnected", "not_ready"]
PAUSED_KINDS: frozenset[str] = frozenset({"protective_stop", "safeguard_stop", "paused"})


@dataclass(frozen=True)
class RobotFault:
    """The robot cannot work: disconnected, not running, stopped, or its program is silent.

    Sent again when the reasons or the kind change (the Dashboard may name the kind a moment
    after the registers showed the stop)."""

    reasons: tuple[str, ...]
    kind: FaultKind = "not_ready"

    @property
    def task_kept(self) -> bool:
        """A paused program resumes the task in hand on `play`."""
        return self.kind in PAUSED_KINDS

    @property
    def reason(self) -> str:
        return "; ".join(self.reasons)


@dataclass(frozen=True)
class RobotFaultCleared:
    previous: tuple[str, ...]


@dataclass(frozen=True)
class CommandTaken:
    seq: int
    code: Command
    program: int


@dataclass(frozen=True)
class CommandFinished:
    """The robot reports the end of a command: done, failed (with FAULT) or aborted."""

    seq: int
    code: Command
    program: int
    status: Status
    fault: int = 0


@dataclass(frozen=True)
class CommandLost:
    """A command that will never run: one the robot had taken is gone (the robot restarted), or
    one not yet taken was withdrawn (a fault, a `play`, `withdraw()`). Never resent by the
    driver; the controller decides again (robot delegate)."""

    seq: int
    code: Command
    program: int
    reason: str


@dataclass(frozen=True)
class HandshakeRepaired:
    """At start-up CMD_SEQ ≠ ACK_SEQ and no command of ours explained it: CMD_SEQ was set
    back to ACK_SEQ (journaled, DESIGN §12)."""

    cmd_seq: int
    ack_seq: int


@dataclass(frozen=True)
class DashboardAction:
    """The controller acted at the robot's Dashboard (load, play, unlock, power on, …): the
    command and the robot's reply, for the journal. The Dashboard has no authentication: a
    record of every action is what the cell has to go by (DESIGN §12, network trust)."""

    command: str
    reply: str | None  # None: no reply came
    ok: bool = True  # False: refused (Local mode) or no reply


@dataclass(frozen=True)
class RobotConnected:
    readback: tuple[int, ...]  # 132..136 as read right after (re)connecting


@dataclass(frozen=True)
class RobotDisconnected:
    reason: str


@dataclass(frozen=True)
class CommandWritten:
    """The driver wrote a command (CMD_SEQ `seq`), or adopted one written before a restart:
    the journal notes the sequence number the robot now holds."""

    seq: int
    code: int
    program: int
    job: int


@dataclass(frozen=True)
class Pending:
    """The driver's handshake as callers may see it (read-only): what waits to be written,
    what is on the wire and not yet taken, and whether a withdrawal is being decided."""

    queued: bool = False  # a command waits to be written
    inflight: bool = False  # a command is written (or being written) and not finished
    untaken: bool = False  # ... and the robot has not taken it yet
    withdrawing: bool = False  # a withdrawal of a written command is not decided yet

    @property
    def settling(self) -> bool:
        """The handshake needs another scan to settle (a command to write or to see taken)."""
        return self.queued or self.withdrawing or self.untaken


@dataclass(frozen=True)
class Reconciled:
    """A restarted controller's last command against what the robot holds (DESIGN §8)."""

    ours: bool  # CMD_SEQ, CMD_CODE and CMD_PROGRAM as journaled: adopted, never rewritten
    taken: bool = False  # ACK_SEQ = the journaled seq
    finished: bool = False  # ... and its STATUS already says how it ended


RobotEvent = (CommandWritten | RobotFault | RobotFaultCleared | CommandTaken | CommandFinished
              | CommandLost | RobotConnected | RobotDisconnected | HandshakeRepaired
              | DashboardAction)
