"""What the robot driver's events mean to the scan: one mapping for both worlds.

The bus world (the driver on its poller thread) and the virtual-time world (the same driver
over the in-process link to the simulated robot) turn the driver's events — CommandFinished,
CommandLost, RobotFault with its kind, … — into the robot chart's inputs here, once, so the
simulation cannot read a stop differently from the real cell.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from cellctl import logs
from cellctl.core.levels import level_number
from cellctl.core.model import Cell
from cellctl.runtime.ports.events import (
    EmergencyStop,
    ProtectiveStop,
    RobotAborted,
    RobotCleared,
    RobotFailed,
    RobotFinished,
    RobotHomed,
    RobotStatus,
)
from drivers import ur_registers as ur
from drivers.robot_events import (
    CommandFinished,
    CommandLost,
    CommandTaken,
    DashboardAction,
    HandshakeRepaired,
    RobotConnected,
    RobotDisconnected,
    RobotFault,
    RobotFaultCleared,
    RobotState,
)
from drivers.robot_ops import Abort, Execute, Home
from statecharts.commands import RobotCommand

_log = logs.get_logger("cellctl.runtime.ports.robot_map")


@dataclass
class RobotTrack:
    """What the world knows of the robot's work: the task of the execute in flight and
    whether the controller asked for its abort."""

    task: str | None = None
    abort_sent: bool = False
    lost: str | None = None  # the task a stop already reported lost (its ABORTED to come)


def robot_status(e: Any, state: RobotState, track: RobotTrack, now: float,
                 records: list[dict[str, Any]], level: int | None = None,
                 ) -> list[RobotStatus]:
    """The robot chart's inputs for one driver event (`records`: what the journal keeps)."""
    out: list[RobotStatus] = []
    emit = out.append

    if isinstance(e, CommandTaken):
        records.append({"kind": "robot_taken", "t": now, "seq": e.seq, "code": int(e.code),
                        "program": e.program})
    elif isinstance(e, CommandFinished):
        records.append({"kind": "robot_finished", "t": now, "seq": e.seq, "code": int(e.code),
                        "status": int(e.status), "fault": e.fault})
        if e.code == ur.Command.HOME:
            emit(RobotHomed(now))
            return out
        task, track.task = track.task, None
        lost, track.lost = track.lost, None
        if e.status == ur.Status.ABORTED and not track.abort_sent and (
                task is None or task == lost):
            return out  # the restarted program's word on a task already reported lost
        if e.status == ur.Status.DONE:  # also an abort that came after the task's end
            emit(RobotFinished(now, task))
        elif e.status == ur.Status.FAILED:
            emit(RobotFailed(now, task, e.fault))
        elif track.abort_sent:
            emit(RobotAborted(now, task))
        else:  # aborted by the robot itself (a program stopped under it): task lost
            _lost(track, task, "robot program stopped", state.ok, now, emit)
    elif isinstance(e, CommandLost):
        records.append({"kind": "robot_lost", "t": now, "seq": e.seq, "reason": e.reason})
        _log.warning("robot command lost", reason=e.reason, agent="robot", task=track.task,
                     level=level_number(level))
        if e.code == ur.Command.EXECUTE and (track.task is None
                                             or track.task != track.lost):
            _lost(track, track.task, e.reason, state.ok, now, emit)  # redone after homing
    elif isinstance(e, RobotFault):
        kind = getattr(e, "kind", None) or ("emergency_stop" if state.emergency_stop
                                            else "stop")
        records.append({"kind": "robot_fault", "t": now, "fault": kind, "reason": e.reason})
        _log.warning("robot fault", fault=kind, reason=e.reason, agent="robot",
                     task=track.task, level=level_number(level))
        # an emergency stop (or a stopped program) loses the task in hand; every other
        # stop holds it: it goes on when the stop clears (paused, not stopped)
        if kind not in ("emergency_stop", "program_stopped"):
            emit(ProtectiveStop(now, track.task, e.reason))
        elif track.task is None or track.task != track.lost:  # once per task
            _lost(track, track.task, e.reason, False, now, emit)
    elif isinstance(e, RobotConnected):
        records.append({"kind": "robot_connected", "t": now, "readback": list(e.readback)})
    elif isinstance(e, DashboardAction):
        records.append({"kind": "robot_dashboard", "t": now, "command": e.command,
                        "reply": e.reply, "ok": e.ok})
    elif isinstance(e, HandshakeRepaired):
        records.append({"kind": "robot_repaired", "t": now, "cmd_seq": e.cmd_seq,
                        "ack_seq": e.ack_seq})
        _log.warning("robot command registers repaired at start-up", cmd_seq=e.cmd_seq,
                     ack_seq=e.ack_seq, agent="robot", level=level_number(level))
    elif isinstance(e, RobotDisconnected):
        records.append({"kind": "robot_disconnected", "t": now, "reason": e.reason})
    elif isinstance(e, RobotFaultCleared):
        records.append({"kind": "robot_cleared", "t": now})
        emit(RobotCleared(now))
    return out


def _lost(track: RobotTrack, task: str | None, reason: str, cleared: bool, now: float,
          emit: Callable[[RobotStatus], None]) -> None:
    """The task in hand is gone (an e-stop, a stopped program, a robot that restarted):
    reported once — its ABORTED after the restart, a repeated fault, say nothing more — the
    chart homes and the task is done again."""
    track.lost = task
    emit(EmergencyStop(now, task, reason))
    if cleared:
        emit(RobotCleared(now))


def robot_op(c: RobotCommand, cell: Cell, track: RobotTrack, position: int,
             home_program: int) -> Execute | Home | Abort | None:
    """The driver operation for the robot chart's command: the task's program (or number),
    the home program, or an abort — for the job at `position` in the shift (CMD_JOB)."""
    if c.code == "execute" and c.task is not None:
        track.task, track.abort_sent, track.lost = c.task, False, None
        task = cell.tasks[c.task]
        return Execute(task.robot.program or task.number, position)
    if c.code == "home":
        track.task = None
        return Home(home_program, position)
    if c.code == "abort":
        track.abort_sent = True
        return Abort(position)
    return None
