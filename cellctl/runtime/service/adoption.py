"""Crash resume at the robot: adopt the journal's last command only when the robot holds
exactly it (DESIGN §8).

The journal has each robot command with its CMD_SEQ before it is written; after a restart
the command registers are read once, before the poller's scans. CMD_SEQ, CMD_CODE and
CMD_PROGRAM all as journaled: the command is ours, followed as in flight and never written
again. Anything else — a number an earlier shift, a foreign client or a torn withdrawal left
there — is not ours: the chart's execute writes the task anew with a new seq.
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from typing import Any

from cellctl import logs
from cellctl.core.model import Cell
from drivers import ur_registers as ur
from drivers.robot_events import Handshake

_log = logs.get_logger("cellctl.runtime.service.adoption", agent="robot")


async def read_command_registers(driver: Any, stopping: Callable[[], bool]) -> list[int] | None:
    """128..137 as the robot holds them, retried until read (None: the poller stops)."""
    while not stopping():
        try:
            return list(await driver.readback())
        except Exception as e:  # noqa: BLE001 - unreachable: try again
            _log.info("robot readback failed, retrying", reason=str(e), agent="robot")
            await asyncio.sleep(0.5)
    return None


def adoption(cell: Cell, intent: Any, regs: list[int],
             position: int) -> tuple[Handshake | None, bool]:
    """The command to adopt (None: not ours) and whether it finished while down."""
    held = {name: regs[addr - ur.CMD_SEQ] for name, addr in (
        ("cmd_seq", ur.CMD_SEQ), ("code", ur.CMD_CODE), ("program", ur.CMD_PROGRAM),
        ("ack_seq", ur.ACK_SEQ), ("status", ur.STATUS),
        ("status_program", ur.STATUS_PROGRAM))}
    task = cell.tasks[intent.task]
    program = intent.program or task.robot.program or task.number
    ours = (intent.seq is not None and held["cmd_seq"] == intent.seq
            and held["code"] == int(ur.Command.EXECUTE) and held["program"] == program)
    _log.info("robot command of the resumed shift", task=intent.task, seq=intent.seq,
              ours=ours, agent="robot", **held)
    if not ours:
        return None, False
    taken = held["ack_seq"] == intent.seq
    # a STATUS speaks of our task only for our STATUS_PROGRAM
    finished = (taken and held["status_program"] == program
                and held["status"] not in (int(ur.Status.IDLE), int(ur.Status.BUSY)))
    return Handshake(ur.Command.EXECUTE, program, position, seq=intent.seq, written=True,
                     taken=taken), finished
