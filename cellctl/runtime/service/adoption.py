"""Crash resume at the robot: the journal's last command handed to the driver's public
`reconcile` (DESIGN §8).

The journal has each robot command with its CMD_SEQ before it is written; the driver reads
the command registers once, before its scans, and adopts the command only when the robot
holds exactly it (CMD_SEQ, CMD_CODE and CMD_PROGRAM as journaled). This side knows the cell
file (which program the task runs) and the journal (which seq, which job position); the
registers are the driver's business.
"""

from __future__ import annotations

from collections.abc import Callable

from cellctl import logs
from cellctl.core.model import Cell
from cellctl.runtime.service.resume import RobotIntent
from drivers.robot import RobotDriver
from drivers.robot_events import Reconciled

_log = logs.get_logger("cellctl.runtime.service.adoption", agent="robot")


def intent_program(cell: Cell, intent: RobotIntent) -> int:
    """The program number the journaled execute asked for."""
    task = cell.tasks[intent.task or ""]
    return int(intent.program or task.robot.program or task.number)


async def reconcile_intent(driver: RobotDriver, cell: Cell, intent: RobotIntent | None,
                           position: int, stopping: Callable[[], bool]) -> Reconciled | None:
    """The resumed shift's last execute against the robot (None: nothing to reconcile, or
    asked to stop first)."""
    if intent is None or intent.code != "execute" or intent.task is None:
        return None
    r = await driver.reconcile(intent.seq, intent_program(cell, intent), position, stopping)
    if r is not None:
        _log.info("robot command of the resumed shift reconciled", task=intent.task,
                  seq=intent.seq, ours=r.ours, taken=r.taken, finished=r.finished)
    return r
