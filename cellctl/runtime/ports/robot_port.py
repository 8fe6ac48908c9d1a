"""The robot port: the robot chart's commands out, its typed status changes in (DESIGN §8).

One port for every world; what differs is the back-end (`RobotBackend`): the driver on its
poller thread over Modbus TCP (`robot_backends.BusRobot`), or the same driver over the
in-process link to the simulated robot, on the virtual clock (`robot_backends.InProcessRobot`).
Here, once: a `RobotCommand` becomes the driver's `robot_ops` value (with the CMD_SEQ chosen
and journaled before it is written), and the driver's events become the chart's inputs
(`robot_map`), with the records the journal keeps.
"""

from __future__ import annotations

import dataclasses
from abc import ABC, abstractmethod
from collections.abc import Callable
from typing import Any

from cellctl import logs
from cellctl.core.levels import level_number
from cellctl.core.model import Cell
from cellctl.runtime.ports.base import Health, Port
from cellctl.runtime.ports.events import RobotStatus
from cellctl.runtime.ports.robot_map import RobotTrack, robot_op, robot_status
from drivers import ur_registers as ur
from drivers.robot_events import CommandWritten, RobotEvent, RobotState
from drivers.robot_ops import Abort, Execute, RobotOp, Withdraw
from statecharts.commands import RobotCommand

_log = logs.get_logger("cellctl.runtime.ports.robot_port")
Seen = tuple[float, RobotEvent, RobotState]  # when, what the driver said, its state then


class RobotBackend(ABC):
    """Where the robot driver runs: the small face the robot port needs of it."""

    @abstractmethod
    def take(self, now: float) -> tuple[RobotState, list[Seen]]:
        """The latest state and the driver's events since the last take (the scan's beat)."""

    @abstractmethod
    def submit(self, op: RobotOp) -> None:
        """Hand one operation to the driver (thread-safe where the driver has a thread)."""

    def settle(self) -> list[Seen]:
        """After the output image's operations: the driver's events they caused at once."""
        return []

    def withdraw(self, reason: str) -> list[Seen]:
        """The cell faulted: nothing not yet taken may start (DESIGN §7.1)."""
        self.submit(Withdraw(reason))
        return []

    def next_seq(self) -> int | None:
        """The CMD_SEQ to journal with the next command (None: the driver chooses)."""
        return None

    def stale(self) -> str | None:
        """Why the state read is not to be trusted (the I/O side went silent), or None."""
        return None

    def next_event(self, now: float) -> float | None:
        """Virtual time: when the robot can next change by itself (None: not known)."""
        return None


class RobotPort(Port[RobotStatus, RobotCommand]):
    """The robot as the scan sees it."""

    name = "robot"

    def __init__(self, cell: Cell, backend: RobotBackend,
                 records: list[dict[str, Any]] | None = None) -> None:
        self.cell = cell
        self.backend = backend
        self.home_program = ur.home_program(cell.robot)
        self.track = RobotTrack()  # the execute in flight, its abort, a task reported lost
        self.records: list[dict[str, Any]] = [] if records is None else records
        self.position = 0  # the job's position in the shift, from 1 (CMD_JOB)
        self.level: int | None = None  # for the logs and records
        self.reason: str | None = "robot not started"
        self.last_seq: int | None = None  # the CMD_SEQ last chosen (a resume: the journal's)
        self._adopted: set[str] = set()  # tasks the robot runs already (a resumed shift)
        self._now = 0.0
        self._out: list[RobotStatus] = []
        self._io: list[Callable[[], None]] = []

    # the port face ----------------------------------------------------------------------
    def poll(self, now: float) -> tuple[RobotStatus, ...]:
        self._now = now
        state, seen = self.backend.take(now)
        reason = "; ".join(state.faults) if state.faults else None
        self.reason = self.backend.stale() or reason
        self._absorb(seen)
        out, self._out = self._out, []
        return tuple(out)

    def apply(self, command: RobotCommand) -> None:
        """Stage the driver operation for the chart's command (handed over by `take_io`)."""
        op = robot_op(command, self.cell, self.track, self.position, self.home_program)
        if op is None:
            return
        if isinstance(op, Execute) and command.task in self._adopted:
            self._adopted.discard(command.task)
            _log.info("robot task adopted, not written again", task=command.task,
                      agent="robot", level=level_number(self.level))
            return
        seq = self._choose_seq()
        op = dataclasses.replace(op, seq=seq)
        self.records.append({"kind": "robot_command", "t": self._now, "code": command.code,
                             "task": command.task, "level": level_number(self.level),
                             "seq": seq,
                             "program": None if isinstance(op, Abort) else op.program,
                             "job": self.position})
        self._io.append(lambda: self.backend.submit(op))

    def health(self) -> Health:
        return Health(self.reason is None, self.reason)

    def next_event(self) -> float | None:
        if self._out:
            return self._out[0].time
        return self.backend.next_event(self._now)

    # the rest of the robot's face -------------------------------------------------------
    def take_io(self) -> list[Callable[[], None]]:
        """The staged operations, in order, for the I/O side (after the journal commits)."""
        io, self._io = self._io, []
        return io

    def settle(self) -> None:
        self._absorb(self.backend.settle())

    def withdraw(self, reason: str) -> None:
        self._absorb(self.backend.withdraw(reason))

    def adopt(self, task: str) -> None:
        """A resumed shift: the robot already has `task` (taken before the restart); the
        chart's execute for it is not written again."""
        self._adopted.add(task)
        self.track.task = task

    def _choose_seq(self) -> int | None:
        """The next command's CMD_SEQ, chosen in the scan so the journal has it before it is
        written: the driver's `next_seq` (ahead of both numbers the robot holds, DESIGN
        §7.1), and ahead of the last one chosen, which the robot may not show yet (§8)."""
        seq = self.backend.next_seq()
        if seq is None:
            return None
        if self.last_seq and not ur.seq_ahead(seq, self.last_seq):
            seq = ur.next_seq(self.last_seq)
        self.last_seq = seq
        return seq

    def _absorb(self, seen: list[Seen]) -> None:
        for t, e, state in seen:
            if isinstance(e, CommandWritten):
                self.records.append({"kind": "robot_written", "t": self._now, "seq": e.seq,
                                     "code": e.code, "program": e.program, "job": e.job,
                                     "task": self.track.task})
            else:  # the one mapping of the driver's events to the chart's inputs
                self._out += robot_status(e, state, self.track, t, self.records, self.level)
