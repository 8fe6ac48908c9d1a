"""What the controller asks of the robot driver: one frozen value per operation.

The robot chart's `RobotCommand` (execute / home / abort a task) becomes one of these at the
robot port — with the task's program number, the job's position and the CMD_SEQ the scan
chose and journaled — and the driver takes it whole (`RobotDriver.apply`). A `Handshake` is
what the driver then follows on the wire; these only say what was asked.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Execute:
    """Run a task's program (written as soon as the robot is ready)."""

    program: int
    job: int
    seq: int | None = None  # the CMD_SEQ journaled with it (None: the driver chooses)


@dataclass(frozen=True)
class Home:
    """Run the home program."""

    program: int
    job: int
    seq: int | None = None


@dataclass(frozen=True)
class Abort:
    """Abort whatever runs (written at the next scan, busy or not)."""

    job: int
    seq: int | None = None


@dataclass(frozen=True)
class Withdraw:
    """Give up every execute/home not yet taken (the cell faulted)."""

    reason: str


RobotOp = Execute | Home | Abort | Withdraw
