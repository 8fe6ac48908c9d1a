"""The plant's requests (OPC UA methods) as input-image events, answered by the scan.

A method call on the server's thread becomes a `PlantRequest` in a `PlantInbox`; the scan
takes the inbox's requests into its input image like panel presses (DESIGN §8), and the
`PlantDesk` decides each one on the scan thread against the cell chart: EnqueueJobs appends
to a running shift, StartShift starts the next one once the last is complete, Hold holds at
the next level boundary until Release. Every decision is a `PlantCall` on the trail (so it is
journaled and in the report's messages, with the caller's user name) and its answer goes back
to the caller only after the scan's records are committed.
"""

from __future__ import annotations

import queue
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from cellctl import logs
from cellctl.core.model import Cell

GOOD, BAD_STATE, BAD_ARGUMENT = "Good", "BadInvalidState", "BadInvalidArgument"
BAD_NOT_SUPPORTED = "BadNotSupported"
METHODS = ("EnqueueJobs", "StartShift", "Hold", "Release")
_log = logs.get_logger("cellctl.runtime.ports.plant")


@dataclass(frozen=True)
class PlantRequest:
    """One method call waiting for its scan (an input-image event of its own type);
    `reply(status, reason)` answers the caller."""

    method: str
    args: tuple[Any, ...]
    user: str
    reply: Callable[[str, str], None] = field(repr=False, default=lambda s, r: None)
    # the scan takes the request only if the caller has not given up on it (time-out)
    claim: Callable[[], bool] = field(repr=False, default=lambda: True)


@dataclass(frozen=True)
class PlantCall:
    """A decided request (a trail item: journaled, shown in the report's messages)."""

    user: str
    method: str
    arguments: tuple[Any, ...]
    status: str
    reason: str
    time: float
    jobs: tuple[str, ...] = ()  # EnqueueJobs/StartShift: the shift's jobs after the call

    @property
    def accepted(self) -> bool:
        return self.status == GOOD


class PlantInbox:
    """Requests from the server's thread to the scan (thread-safe, never blocks the scan)."""

    def __init__(self) -> None:
        self._q: queue.SimpleQueue[PlantRequest] = queue.SimpleQueue()

    def put(self, req: PlantRequest) -> None:
        self._q.put(req)

    def pending(self) -> bool:
        """A request waits (a virtual clock must scan next, not jump past it)."""
        return not self._q.empty()

    def take(self) -> list[PlantRequest]:
        out = []
        while True:
            try:
                out.append(self._q.get_nowait())
            except queue.Empty:
                return out


def check_jobs(cell: Cell, jobs: Sequence[Any]) -> str | None:
    """Why a list of job names is refused (None: every one is a job of the cell file)."""
    if not jobs:
        return "no jobs given"
    bad = [j for j in jobs if not isinstance(j, str) or j not in cell.jobs]
    if bad:
        return (f"unknown job(s) {', '.join(map(repr, bad))} (the cell file's jobs: "
                f"{', '.join(cell.jobs)})")
    return None


class PlantDesk:
    """Decides the plant's requests on the scan thread. `start_shift(jobs)` is the owner's
    way to begin a new shift (the controller's: a new journal shift); None where a new shift
    cannot start (the simulation)."""

    def __init__(self, runner: Any, start_shift: Callable[[list[str]], None] | None = None
                 ) -> None:
        self.runner = runner
        self.start_shift = start_shift

    def handle(self, req: PlantRequest) -> PlantCall:
        chart = self.runner.cellchart
        now = self.runner.now
        status, reason = self._decide(req, chart)
        call = PlantCall(req.user, req.method, tuple(req.args), status, reason, now,
                         tuple(self.runner.cellchart.shift)
                         if req.method in ("EnqueueJobs", "StartShift") and status == GOOD
                         else ())
        log = _log.info if status == GOOD else _log.warning
        log("plant request", method=req.method, user=req.user, arguments=list(req.args),
            status=status, reason=reason, job=chart.job, level=None, task=None, agent=None)
        return call

    def _decide(self, req: PlantRequest, chart: Any) -> tuple[str, str]:
        running = chart.is_job(allow_substates=True)
        if req.method == "EnqueueJobs":
            jobs = list(req.args[0]) if req.args else []
            why = check_jobs(self.runner.cell, jobs)
            if why is not None:
                return BAD_ARGUMENT, why
            if not running:
                return BAD_STATE, _not_running(chart) + ": use StartShift"
            chart.enqueue(jobs)
            return GOOD, f"queued {', '.join(jobs)}: the shift has {len(chart.shift)} jobs"
        if req.method == "StartShift":
            jobs = list(req.args[0]) if req.args else []
            why = check_jobs(self.runner.cell, jobs)
            if why is not None:
                return BAD_ARGUMENT, why
            if running:
                return BAD_STATE, (f"a shift is running (job {chart.job}, position "
                                   f"{chart.position + 1} of {len(chart.shift)}): use "
                                   "EnqueueJobs")
            if chart.is_fault():
                return BAD_STATE, (f"the shift ended in fault ({chart.fault_reason}): a person "
                                   "clears the cause and restarts the service")
            if self.start_shift is None:
                return BAD_NOT_SUPPORTED, "this run cannot start another shift"
            self.start_shift(jobs)
            return GOOD, f"shift started: {', '.join(jobs)}"
        if req.method == "Hold":
            reason = str(req.args[0]) if req.args else ""
            if not reason.strip():
                return BAD_ARGUMENT, "Hold needs a reason"
            if not running:
                return BAD_STATE, _not_running(chart)
            if chart.plant_hold is not None:
                return BAD_STATE, f"already held: {chart.plant_hold}"
            chart.hold_plant(reason)
            return GOOD, f"holding at the next level boundary: {reason}"
        if req.method == "Release":
            if chart.plant_hold is None:
                return BAD_STATE, "not held"
            chart.release_plant()
            return GOOD, "released"
        return BAD_NOT_SUPPORTED, f"unknown method {req.method}"


def _not_running(chart: Any) -> str:
    if chart.is_idle():
        return "no shift running"
    return "the shift is complete" if chart.is_ended() else "the shift ended in fault"
