"""Crash resume at the robot (DESIGN §8): the driver's side of the reconciliation.

The journal has each robot command with its CMD_SEQ before it is written; after a restart
the command registers are read once, on a connection of their own, before the scans begin.
CMD_SEQ, CMD_CODE and CMD_PROGRAM all as journaled: the command is ours, followed as in flight
and never written again. Anything else — a number an earlier shift, a foreign client or a torn
withdrawal left there — is not ours: the controller writes the task anew with a new seq.
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from typing import TYPE_CHECKING

from drivers import ur_registers as ur
from drivers.robot_events import Handshake, Reconciled

if TYPE_CHECKING:
    from drivers.robot import RobotDriver

RETRY_S = 0.5


async def read_command_registers(d: RobotDriver, stopping: Callable[[], bool]
                                 ) -> list[int] | None:
    """128..137 as the robot holds them, retried until read (None: asked to stop)."""
    while not stopping():
        try:
            return list(await d.readback())
        except Exception as e:  # noqa: BLE001 - unreachable: try again
            d.log.info("robot readback failed, retrying", reason=str(e))
            await asyncio.sleep(RETRY_S)
    return None


def held_command(regs: list[int]) -> dict[str, int]:
    """The command registers by name (128..137 as read back)."""
    return {name: regs[addr - ur.CMD_SEQ] for name, addr in (
        ("cmd_seq", ur.CMD_SEQ), ("code", ur.CMD_CODE), ("program", ur.CMD_PROGRAM),
        ("ack_seq", ur.ACK_SEQ), ("status", ur.STATUS),
        ("status_program", ur.STATUS_PROGRAM))}


def judge(regs: list[int], seq: int | None, program: int) -> Reconciled:
    """Whether the robot holds exactly our execute `seq` of `program`, taken or finished."""
    held = held_command(regs)
    ours = (seq is not None and held["cmd_seq"] == seq
            and held["code"] == int(ur.Command.EXECUTE) and held["program"] == program)
    if not ours:
        return Reconciled(False)
    taken = held["ack_seq"] == seq
    # a STATUS speaks of our task only for our STATUS_PROGRAM
    finished = (taken and held["status_program"] == program
                and held["status"] not in (int(ur.Status.IDLE), int(ur.Status.BUSY)))
    return Reconciled(True, taken, finished)


async def reconcile(d: RobotDriver, seq: int | None, program: int, job: int,
                    stopping: Callable[[], bool]) -> Reconciled | None:
    """Read the command registers and adopt the journaled execute if it is ours."""
    regs = await read_command_registers(d, stopping)
    if regs is None:
        return None
    r = judge(regs, seq, program)
    d.log.info("robot command of the resumed shift", seq=seq, ours=r.ours, **held_command(regs))
    if r.ours:
        d.adopt(Handshake(ur.Command.EXECUTE, program, job, seq=seq, written=True,
                          taken=r.taken))
    return r
