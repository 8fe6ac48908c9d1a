"""The input side of the scan: the ports' events frozen into the input image, and the robot's
status changes dispatched to the robot chart by type (DESIGN §8).

A port that raises, or hands the scan something that is none of the input image's types, is
a counted, logged fault of that port — its events of that scan are dropped, the scan goes
on — never an exception in the scan. The robot's stops are timed here too: the time a stop
held the task in hand does not count against its remaining time or its timeout.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Protocol

from cellctl import logs
from cellctl.core.scheduler.execution import Message
from cellctl.runtime.ports.base import Health
from cellctl.runtime.ports.events import (
    ROBOT_STATUS,
    STOPS,
    EmergencyStop,
    PanelHealth,
    ProtectiveStop,
    RobotAborted,
    RobotCleared,
    RobotFailed,
    RobotFinished,
    RobotHomed,
    RobotStatus,
)
from cellctl.runtime.ports.plant import PlantRequest
from cellctl.runtime.scan.image import InputEvent
from cellctl.runtime.scan.timers import ScanTimers
from statecharts.robot import RobotChart

INPUT_TYPES = (Message, PanelHealth, PlantRequest, *ROBOT_STATUS)
_log = logs.get_logger("cellctl.runtime.scan.inputs")


class Source(Protocol):
    def read(self, now: float) -> Sequence[InputEvent]: ...
    def health(self) -> tuple[Health, Health]: ...


class InputReader:
    """Reads the world's ports once a scan; whatever they do, the scan gets typed values."""

    def __init__(self) -> None:
        self.faults: dict[str, int] = {}  # what went wrong, how often (a port's fault)
        self.last_fault: str | None = None

    def _fault(self, what: str, reason: str) -> None:
        self.faults[what] = self.faults.get(what, 0) + 1
        self.last_fault = reason
        _log.warning("port fault", reason=reason, count=self.faults[what], job=None,
                     level=None, task=None, agent=None)

    def events(self, world: Source, now: float) -> tuple[InputEvent, ...]:
        try:
            raw: Any = world.read(now)
            items = list(raw)
        except Exception as e:  # noqa: BLE001 - a port's bug is its fault, not the scan's
            self._fault("raised", f"the ports' read raised {type(e).__name__}: {e}")
            return ()
        good = tuple(e for e in items if isinstance(e, INPUT_TYPES))
        if len(good) != len(items):
            bad = next(e for e in items if not isinstance(e, INPUT_TYPES))
            self._fault("garbage", f"{len(items) - len(good)} input(s) of no input type "
                                   f"dropped (e.g. {type(bad).__name__})")
        return good

    def health(self, world: Source) -> tuple[Health, Health]:
        try:
            robot, panel = world.health()
            if isinstance(robot, Health) and isinstance(panel, Health):
                return robot, panel
            why = "the ports' health is not a Health pair"
        except Exception as e:  # noqa: BLE001 - not ready, with the reason
            why = f"the ports' health raised {type(e).__name__}: {e}"
        self._fault("health", why)
        return Health(False, why), Health(False, why)


class StopTime:
    """Seconds the robot's current motion was held by stops (paused, not lost)."""

    def __init__(self) -> None:
        self.since: float | None = None  # a stop holds since then
        self.held = 0.0

    def note(self, e: RobotStatus) -> None:
        if isinstance(e, STOPS) and self.since is None:
            self.since = e.time
        elif isinstance(e, RobotCleared) and self.since is not None:
            self.held += e.time - self.since
            self.since = None

    @property
    def stopped(self) -> bool:
        return self.since is not None


def robot_status(chart: RobotChart, timers: ScanTimers, timer: str, e: RobotStatus) -> None:
    """One robot status change to the robot chart (and the task timer: a stop pauses it)."""
    match e:
        case RobotFailed():
            chart.failed(fault=f"fault code {e.fault}", time=e.time)
        case ProtectiveStop():
            timers.pause(timer, e.time)
            chart.protective_stop(time=e.time)
        case RobotCleared():
            timers.resume(timer, e.time)
            chart.cleared(time=e.time)
        case EmergencyStop():
            chart.emergency_stop(time=e.time)
        case RobotFinished():
            chart.finished(time=e.time)
        case RobotAborted():
            chart.aborted(time=e.time)
        case RobotHomed():
            chart.homed(time=e.time)
