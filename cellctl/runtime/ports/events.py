"""What crosses from the devices into the scan: one frozen type per crossing (DESIGN §8).

A press is the core's `Message` from the moment it leaves the panel port; the robot's status
changes are the small family below (the robot chart's inputs, in its own words); the panel's
health is `PanelHealth`; the plant's requests are `faces.mes.PlantRequest`; a finished plan
is the core's `Plan`. The scan dispatches on these types, never on strings.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class RobotFinished:
    """The robot ended its task done (also an abort that came after the task's end)."""

    time: float
    task: str | None = None


@dataclass(frozen=True)
class RobotFailed:
    """The robot's program reported the task failed, with its fault code."""

    time: float
    task: str | None = None
    fault: int = 1


@dataclass(frozen=True)
class RobotAborted:
    """The task the controller asked to abort has stopped."""

    time: float
    task: str | None = None


@dataclass(frozen=True)
class RobotHomed:
    """The robot is back at its home position."""

    time: float


@dataclass(frozen=True)
class ProtectiveStop:
    """A stop that holds the task in hand: it goes on when the stop clears."""

    time: float
    task: str | None = None
    reason: str = ""


@dataclass(frozen=True)
class EmergencyStop:
    """The task in hand is lost (an e-stop, a stopped program, a robot that restarted)."""

    time: float
    task: str | None = None
    reason: str = ""


@dataclass(frozen=True)
class RobotCleared:
    """The robot's stop (or fault) cleared."""

    time: float


RobotStatus = (RobotFinished | RobotFailed | RobotAborted | RobotHomed | ProtectiveStop
               | EmergencyStop | RobotCleared)
ROBOT_STATUS = (RobotFinished, RobotFailed, RobotAborted, RobotHomed, ProtectiveStop,
                EmergencyStop, RobotCleared)
STOPS = (ProtectiveStop, EmergencyStop)


@dataclass(frozen=True)
class PanelHealth:
    """The panel came online or was lost (its heartbeat), with the reason when lost."""

    time: float
    online: bool
    reason: str | None = None
