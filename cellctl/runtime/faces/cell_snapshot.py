"""The cell as the plant sees it: one frozen value the scan publishes after every scan.

Faces for people and plants (the OPC UA server, the operator screen) never touch the charts:
the scan thread builds a `CellSnapshot` once its output image is settled and swaps it into a
`SnapshotBoard`; a reader on another thread takes the latest one whole. The value is small
(plain strings, numbers and tuples), so building it costs the scan microseconds and reading it
needs no lock beyond the swap. Events that must not be missed between two reads (faults,
holds, jobs and shifts done) are queued beside it.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any

# OPC 40001-1 MachineryItemState, mapped from the cell's state (DESIGN §12)
NOT_AVAILABLE, OUT_OF_SERVICE = "NotAvailable", "OutOfService"
NOT_EXECUTING, EXECUTING = "NotExecuting", "Executing"


@dataclass(frozen=True)
class AgentView:
    """One agent's current task ("" when none), its status, progress 0-1, remaining s."""

    task: str = ""
    status: str = "idle"
    progress: float = 0.0
    remaining: float = 0.0


@dataclass(frozen=True)
class MetricView:
    name: str
    value: float
    bound: float
    kind: str


@dataclass(frozen=True)
class Counters:
    jobs_done: int = 0
    tasks_done: int = 0
    messages_accepted: int = 0
    messages_refused: int = 0
    faults: int = 0
    # cell seconds a job ran while the agent had no task in hand (a rest or pause counts as
    # idle, as in the report's per-job `idle`), since the start
    human_idle_s: float = 0.0
    robot_idle_s: float = 0.0


@dataclass(frozen=True)
class CellSnapshot:
    """What one scan left: `wall` is the scan's wall-clock time (the source timestamp)."""

    seq: int = 0
    wall: float = 0.0
    cell_time: float = 0.0
    state: str = NOT_AVAILABLE  # MachineryItemState.CurrentState
    display: str = "idle"  # the panel's cell state: planning, running, paused, rest, …
    reason: str = ""  # why the cell holds or faulted ("" when it does not)
    jobs: tuple[str, ...] = ()  # the shift's jobs, queued ones included
    position: int = 0  # the job's position in the shift, from 1 (0: none yet)
    job: str = ""
    level: int = 0  # from 1 (0: none)
    cycle_time: float = 0.0  # the plan's c
    plan_levels: tuple[tuple[tuple[str, ...], tuple[str, ...]], ...] = ()  # (human, robot)
    solve_time_s: float = 0.0
    gap: float = 0.0
    human: AgentView = AgentView()
    robot: AgentView = AgentView()
    robot_reason: str = ""  # why the robot is not ready ("" when it is)
    panel_ok: bool = True
    panel_reason: str = ""
    metrics: tuple[MetricView, ...] = ()
    counters: Counters = Counters()
    idle: tuple[float, float] = (0.0, 0.0)  # the job's idle time so far: human, robot
    held: str = ""  # a Hold(reason) of the plant, until Release()
    shift_complete: bool = False


@dataclass(frozen=True)
class CellEvent:
    """Something the plant must hear of even between two reads (OPC UA events)."""

    kind: str  # fault | hold | release | job_done | shift_done
    wall: float
    message: str
    severity: int = 200


@dataclass
class SnapshotBoard:
    """The latest snapshot (swapped whole by the scan thread) and the events not yet read."""

    latest: CellSnapshot = field(default_factory=CellSnapshot)
    events: deque[CellEvent] = field(default_factory=lambda: deque(maxlen=1000))
    changed: threading.Event = field(default_factory=threading.Event)

    def publish(self, snap: CellSnapshot) -> None:
        self.latest = snap  # one reference swap: readers see the old value or the new one
        self.changed.set()

    def event(self, kind: str, message: str, severity: int = 200) -> None:
        self.events.append(CellEvent(kind, time.time(), message, severity))
        self.changed.set()

    def take_events(self) -> list[CellEvent]:
        out = []
        while self.events:
            try:
                out.append(self.events.popleft())
            except IndexError:
                break
        return out


def machinery_state(display: str, started: bool, held: bool) -> str:
    """MachineryItemState from the cell's state (DESIGN §12)."""
    if not started:
        return NOT_AVAILABLE
    if display == "fault":
        return OUT_OF_SERVICE
    if display == "running" and not held:
        return EXECUTING
    return NOT_EXECUTING


def as_dict(snap: CellSnapshot) -> dict[str, Any]:
    """The snapshot as plain data (logs, tests)."""
    from dataclasses import asdict

    return asdict(snap)
