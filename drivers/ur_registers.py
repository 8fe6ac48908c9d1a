"""The UR10e Modbus register map (DESIGN §7.1): the one table the driver, the simulator and the
URScript program agree on.

UR's built-in Modbus server exposes robot state at fixed addresses; the addresses below come
from transcriptions of UR's register sheet, so they are kept here, in one place, where an
integrator can correct them. Our handshake lives on general-purpose registers 128–137.
All registers are unsigned 16-bit; signed values (the six TCP pose values) are two's complement.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from enum import IntEnum
from typing import Any, Literal

Writer = Literal["pc", "robot", "urcontrol"]


@dataclass(frozen=True)
class Register:
    """One row of the register table."""

    addr: int
    name: str
    writer: Writer  # who writes it: the PC, our URScript program, or UR's controller itself
    meaning: str
    signed: bool = False


# General-purpose registers: read/write by the PC and by URScript (read/write_port_register).
GP_FIRST = 128
GP_LAST = 255

# --- our handshake (PC writes 128–131 in one write-multiple-registers request) ---------------
CMD_SEQ = 128
CMD_CODE = 129
CMD_PROGRAM = 130
CMD_JOB = 131
ACK_SEQ = 132
STATUS = 133
STATUS_PROGRAM = 134
PROGRESS = 135
FAULT = 136
HEARTBEAT = 137
PC_HEARTBEAT = 138  # PC: +1 every scan (wraps); the script's watchdog of the PC
PC_WATCHDOG_MS = 139  # PC: at start-up, from [robot] pc_watchdog_ms (0 = off)

HANDSHAKE_FIRST = CMD_SEQ
HANDSHAKE_COUNT = HEARTBEAT - CMD_SEQ + 1  # 128..137
COMMAND_COUNT = CMD_JOB - CMD_SEQ + 1  # 128..131, one write
POLL_COUNT = PC_WATCHDOG_MS - CMD_SEQ + 1  # 128..139: the PC's one read of the handshake
READBACK_FIRST = ACK_SEQ  # after a reconnect the PC reads 132..136 first
READBACK_COUNT = FAULT - ACK_SEQ + 1

# --- UR's built-in state registers ----------------------------------------------------------
ROBOT_MODE = 258
IS_POWER_ON = 260
IS_PROTECTIVE_STOPPED = 261
IS_EMERGENCY_STOPPED = 262
JOINT_FIRST = 270  # 270..275 joint angles, mrad 0..6283 (wrapped)
TCP_FIRST = 400  # 400..405 x, y, z (0.1 mm) and rx, ry, rz (mrad), all six signed

JOINT_COUNT = 6
TCP_COUNT = 6
FLAGS_FIRST = IS_POWER_ON  # 260..262 read together
FLAGS_COUNT = 3


class RobotMode(IntEnum):
    """Register 258 (UR robot mode)."""

    DISCONNECTED = 0
    CONFIRM_SAFETY = 1
    BOOTING = 2
    POWER_OFF = 3
    POWER_ON = 4
    IDLE = 5
    BACKDRIVE = 6
    RUNNING = 7


class Command(IntEnum):
    """CMD_CODE (129)."""

    EXECUTE = 1
    ABORT = 2
    HOME = 3


class Status(IntEnum):
    """STATUS (133)."""

    IDLE = 0
    BUSY = 1
    DONE = 2
    FAILED = 3
    ABORTED = 4


class Fault(IntEnum):
    """FAULT (136): 0 none, else why the program failed (extensible; unknown codes are kept)."""

    NONE = 0
    GRASP_FAILED = 1
    TOOL_FAULT = 2
    TIMEOUT = 3
    UNKNOWN_PROGRAM = 4
    PC_LOST = 5  # the script's watchdog: PC_HEARTBEAT stalled for PC_WATCHDOG_MS (§7.1)
    EMERGENCY_STOP = 6
    BAD_COMMAND = 7
    PROTECTIVE_STOP = 8


def _rows() -> tuple[Register, ...]:
    rows = [
        Register(CMD_SEQ, "CMD_SEQ", "pc",
                 "new command when it changes (1..65535, wraps, never 0)"),
        Register(CMD_CODE, "CMD_CODE", "pc", "1 execute, 2 abort, 3 home"),
        Register(CMD_PROGRAM, "CMD_PROGRAM", "pc", "the task's robot program number"),
        Register(CMD_JOB, "CMD_JOB", "pc", "the job's position in the shift, from 1"),
        Register(ACK_SEQ, "ACK_SEQ", "robot", "the CMD_SEQ the robot has taken"),
        Register(STATUS, "STATUS", "robot", "0 idle, 1 busy, 2 done, 3 failed, 4 aborted"),
        Register(STATUS_PROGRAM, "STATUS_PROGRAM", "robot", "program the status refers to"),
        Register(PROGRESS, "PROGRESS", "robot", "0..100"),
        Register(FAULT, "FAULT", "robot", "0 none, else a code (1 grasp failed, 2 tool fault, …)"),
        Register(HEARTBEAT, "HEARTBEAT", "robot", "+1 at least every 100 ms while running"),
        Register(PC_HEARTBEAT, "PC_HEARTBEAT", "pc", "+1 every scan (wraps): the PC lives"),
        Register(PC_WATCHDOG_MS, "PC_WATCHDOG_MS", "pc",
                 "the script stops the task when PC_HEARTBEAT stalls this long (0 = off)"),
        Register(ROBOT_MODE, "ROBOT_MODE", "urcontrol", "robot mode (RobotMode)"),
        Register(IS_POWER_ON, "IS_POWER_ON", "urcontrol", "is power on (0/1)"),
        Register(IS_PROTECTIVE_STOPPED, "IS_PROTECTIVE_STOPPED", "urcontrol",
                 "is protective stopped (0/1)"),
        Register(IS_EMERGENCY_STOPPED, "IS_EMERGENCY_STOPPED", "urcontrol",
                 "is emergency stopped (0/1)"),
    ]
    rows += [Register(JOINT_FIRST + i, f"JOINT_{i}", "urcontrol", f"joint {i} angle, mrad 0..6283")
             for i in range(JOINT_COUNT)]
    rows += [Register(TCP_FIRST + i, f"TCP_{axis.upper()}", "urcontrol",
                      f"TCP {axis}, 0.1 mm (signed)" if i < 3 else f"TCP {axis}, mrad (signed)",
                      signed=True)
             for i, axis in enumerate(("x", "y", "z", "rx", "ry", "rz"))]
    return tuple(rows)


REGISTERS: tuple[Register, ...] = _rows()
BY_ADDR: dict[int, Register] = {r.addr: r for r in REGISTERS}

# Register ranges the robot's server answers (everything else: exception 0x02 illegal address).
HOLDING_RANGES: tuple[tuple[int, int], ...] = (
    (GP_FIRST, GP_LAST),
    (ROBOT_MODE, ROBOT_MODE),
    (IS_POWER_ON, IS_EMERGENCY_STOPPED),
    (JOINT_FIRST, JOINT_FIRST + JOINT_COUNT - 1),
    (TCP_FIRST, TCP_FIRST + TCP_COUNT - 1),
)
# UR's digital I/O as bits (coils = outputs, discrete inputs = inputs): 0–7 standard,
# 8–15 configurable, 16–17 tool. Kept to whole 16-bit words: 0..31.
BIT_FIRST = 0
BIT_COUNT = 32


def to_signed(value: int) -> int:
    """Two's complement view of a 16-bit register."""
    return value - 0x10000 if value & 0x8000 else value


def to_unsigned(value: int) -> int:
    """Register value for a signed 16-bit integer (clamped to the int16 range)."""
    return max(-0x8000, min(0x7FFF, int(value))) & 0xFFFF


def next_seq(seq: int) -> int:
    """The CMD_SEQ after `seq`: 1..65535, wraps, never 0."""
    return 1 if seq >= 0xFFFF else seq + 1


SEQ_WINDOW = 0x8000  # "ahead" means less than half the 1..65535 cycle ahead


def seq_ahead(seq: int, base: int) -> bool:
    """`seq` is a command the script has not seen: non-zero and ahead of `base` (the script's
    floor: the last CMD_SEQ taken, or the later of ACK_SEQ and CMD_SEQ at start-up) on the
    1..65535 cycle. A CMD_SEQ written back to an older value (a withdrawal) is never ahead,
    whatever the script took or restarted meanwhile (the handshake model's rule, §7.1)."""
    if seq == 0:
        return False
    if base == 0:
        return True
    return 0 < (seq - base) % 0xFFFF < SEQ_WINDOW


def later_seq(a: int, b: int) -> int:
    """The later of two sequence numbers on the cycle (0: none)."""
    return a if seq_ahead(a, b) or a == b else b


def seq_after(cmd_seq: int, ack_seq: int) -> int:
    """The PC's next CMD_SEQ: ahead of both numbers the robot holds (§7.1)."""
    return next_seq(later_seq(cmd_seq, ack_seq))


# The home move (one owner: the controller, the in-process world and the simulated robot all
# read `[robot] home_program` / `home_time` through these)
HOME_PROGRAM = 99  # CMD_PROGRAM of a HOME command unless `[robot] home_program` says
HOME_TIME_S = 5.0  # the home move's nominal duration unless `[robot] home_time` says


def home_program(robot: Mapping[str, Any] | None) -> int:
    """The home program number of a cell file's raw `[robot]` table."""
    return int((robot or {}).get("home_program", HOME_PROGRAM))


def home_time(robot: Mapping[str, Any] | None) -> float:
    """The home move's nominal seconds of a cell file's raw `[robot]` table."""
    return float((robot or {}).get("home_time", HOME_TIME_S))
