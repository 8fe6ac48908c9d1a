"""Planning off the scan (DESIGN §8): the next job's MILP in a worker process.

The scan asks with `submit` and looks with `poll` (never waits); meanwhile it goes on scanning
(heartbeats, the display says "planning", messages are answered "not allowed now") and the
plan arrives as an input of a later scan. The worker is one spawned process kept for the shift
(the solver's libraries load once); it solves under the cell file's deadline, so it returns the
best plan found by then. A worker that dies, or does not answer by the deadline plus a grace, is
killed and replaced, and the job gets a plan with status "error" and the reason — the cell
faults with it, it never hangs. In virtual time the plan comes inline, in the same scan.
"""

from __future__ import annotations

import multiprocessing as mp
import time
from collections.abc import Callable
from multiprocessing.connection import Connection
from typing import Any

from cellctl import logs
from cellctl.core.model import Cell, JobQualityState, Plan, Planner

GRACE_S = 5.0  # past the deadline before a silent worker is killed
_log = logs.get_logger("cellctl.runtime.service.planning")


def error_plan(cell: Cell, job: str, reason: str) -> Plan:
    """A job with no plan: the cell faults with `reason`."""
    return Plan.none(job, "error", reason, solver=cell.assignment.solver)


def milp_or_error(cell: Cell, job: str, state: JobQualityState) -> Plan:
    """The MILP; a solver failure is a plan with status "error" and the reason."""
    from cellctl.core.assignment.solve import solve_job

    try:
        return solve_job(cell, job, state)
    except Exception as e:  # noqa: BLE001 - any solver failure is a job with no plan
        return error_plan(cell, job, f"planner failed: {type(e).__name__}: {e}")


def _serve(conn: Connection, planner: Planner) -> None:
    """The worker: one request at a time until the pipe closes."""
    while True:
        try:
            cell, job, state = conn.recv()
        except (EOFError, OSError):
            return
        conn.send(planner(cell, job, state))


class WorkerPlanning:
    """The planner in a worker process; `first` may answer some jobs inline (given plans)."""

    def __init__(self, planner: Planner = milp_or_error,
                 first: Callable[[Cell, str, JobQualityState], Plan | None] | None = None,
                 clock: Callable[[], float] = time.monotonic, grace_s: float = GRACE_S) -> None:
        self.planner, self.first, self.clock, self.grace_s = planner, first, clock, grace_s
        self._ctx = mp.get_context("spawn")
        self._proc: Any = None
        self._conn: Connection | None = None
        self._asked: tuple[Cell, str, float] | None = None  # cell, job, answer-by
        self._inline: Plan | None = None
        self.solves = 0

    def start(self) -> None:
        """Spawn the worker now (start-up), so the first plan does not pay for it."""
        if self._proc is None or not self._proc.is_alive():
            parent, child = self._ctx.Pipe()
            self._proc = self._ctx.Process(target=_serve, args=(child, self.planner),
                                           name="cellctl-planner", daemon=True)
            self._proc.start()
            child.close()
            self._conn = parent

    def submit(self, cell: Cell, job: str, state: JobQualityState) -> None:
        if self.first is not None:
            plan = self.first(cell, job, state)
            if plan is not None:
                self._inline = plan
                return
        self.start()
        assert self._conn is not None
        deadline = float(cell.assignment.time_limit_s)
        self._asked = (cell, job, self.clock() + deadline + self.grace_s)
        self._conn.send((cell, job, state))
        self.solves += 1
        _log.info("planning", job=job, deadline_s=deadline)

    @property
    def busy(self) -> bool:
        return self._asked is not None

    def poll(self) -> Plan | None:
        if self._inline is not None:
            plan, self._inline = self._inline, None
            return plan
        if self._asked is None or self._conn is None:
            return None
        cell, job, answer_by = self._asked
        try:
            if self._conn.poll(0):
                plan = self._conn.recv()
                self._asked = None
                return plan
        except (EOFError, OSError) as e:
            return self._fail(cell, job, f"planning worker died ({type(e).__name__})")
        if not self._proc.is_alive():
            return self._fail(cell, job, f"planning worker died (exit code "
                                         f"{self._proc.exitcode})")
        if self.clock() > answer_by:
            return self._fail(cell, job, "planning worker did not answer within the "
                                         f"deadline ({cell.assignment.time_limit_s:g} s) "
                                         f"+ {self.grace_s:g} s")
        return None

    def _fail(self, cell: Cell, job: str, reason: str) -> Plan:
        _log.error("planning failed", job=job, reason=reason)
        self._asked = None
        self._kill()
        return error_plan(cell, job, reason)

    def _kill(self) -> None:
        if self._conn is not None:
            self._conn.close()
            self._conn = None
        if self._proc is not None:
            if self._proc.is_alive():
                self._proc.kill()
            self._proc.join(2)
            self._proc = None

    def close(self) -> None:
        self._kill()
