"""The scan's typed images (DESIGN §8): what one scan saw, and what it hands to the I/O side.

An `InputImage` is frozen at the start of the scan — the events the wires queued since the
last scan, the planning worker's finished plan, the robot's and the panel's health with the
reason when not ready, the timers that expired — and the charts are stepped on it alone. The
`OutputImage` is everything the scan decided for the wires: robot commands, the display (the
human's task, the cell's state) and the replies to the presses, handed over in one piece after
the scan's records are durable. A `ScanSnapshot` keeps both with why each agent waits, for the
last N scans (written to the journal on a fault: the py_trees snapshot for a PLC).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from cellctl.core.model import Plan
from cellctl.core.scheduler.execution import Message
from cellctl.runtime.ports.base import Health
from cellctl.runtime.ports.events import PanelHealth, RobotStatus
from cellctl.runtime.ports.plant import PlantRequest
from statecharts.commands import Answered, RobotCommand, ShowTask

__all__ = ["Health", "InputEvent", "InputImage", "OutputCommand", "OutputImage",
           "ScanSnapshot", "snapshot_json"]

# one type per crossing: a press (the core's Message), a robot status change, the panel's
# health, a plant's request
InputEvent = Message | RobotStatus | PanelHealth | PlantRequest
OutputCommand = RobotCommand | ShowTask


@dataclass(frozen=True)
class InputImage:
    time: float
    events: tuple[InputEvent, ...] = ()  # presses, robot status changes, panel health, plant
    plan: Plan | None = None  # a plan the planning worker finished since the last scan
    robot: Health = Health()
    panel: Health = Health()
    timers: tuple[str, ...] = ()  # scan-clock timers that expired by `time`


@dataclass(frozen=True)
class OutputImage:
    time: float
    commands: tuple[OutputCommand, ...] = ()  # of the charts, in order
    display: str = "idle"  # the cell's state for the panel: running, planning, paused, …
    replies: tuple[Answered, ...] = ()  # the answer to each message of this scan


@dataclass(frozen=True)
class ScanSnapshot:
    inputs: InputImage
    outputs: OutputImage
    states: dict[str, str] = field(default_factory=dict)  # chart -> state
    waiting: dict[str, str] = field(default_factory=dict)  # agent -> why it waits
    # chart -> trigger -> times ignored so far in the shift (a chart that drops events shows it)
    ignored: dict[str, dict[str, int]] = field(default_factory=dict)


def snapshot_json(s: ScanSnapshot) -> dict[str, Any]:
    """A snapshot as plain JSON (the journal keeps the last scans before a fault)."""
    def item(x: Any) -> Any:
        return repr(x) if not isinstance(x, str | int | float | bool | type(None)) else x

    return {"t": s.inputs.time,
            "inputs": {"events": [item(e) for e in s.inputs.events],
                       "plan": None if s.inputs.plan is None else s.inputs.plan.job,
                       "robot": [s.inputs.robot.ready, s.inputs.robot.reason],
                       "panel": [s.inputs.panel.ready, s.inputs.panel.reason],
                       "timers": list(s.inputs.timers)},
            "outputs": {"commands": [item(c) for c in s.outputs.commands],
                        "display": s.outputs.display,
                        "replies": [item(r) for r in s.outputs.replies]},
            "states": dict(s.states), "waiting": dict(s.waiting),
            "ignored": {c: dict(n) for c, n in s.ignored.items()}}
