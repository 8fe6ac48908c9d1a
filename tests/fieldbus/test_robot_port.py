"""The robot port over real sockets (DESIGN §8): the robot chart's `RobotCommand` in, the
driver's typed operation on the wire (its CMD_SEQ journaled first), and the robot's status
changes back as typed events — the same port the in-process world uses, on its bus back-end
(the driver on its poller thread, `sim-robot` at the far end of Modbus TCP)."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

from cellctl.core.cellfile import load_cell
from cellctl.runtime.ports.events import ROBOT_STATUS, RobotFinished, RobotHomed
from cellctl.runtime.ports.robot_backends import BusRobot
from cellctl.runtime.ports.robot_poller import RobotPoller
from cellctl.runtime.ports.robot_port import RobotPort
from drivers.robot_modbus import ModbusRobot
from statecharts.commands import RobotCommand

FAST_CELL = Path(__file__).resolve().parent / "data" / "fast_cell.toml"


def _poll_until(port: RobotPort, cond: Any, seen: list[Any], timeout: float = 20.0) -> bool:
    end = time.monotonic() + timeout
    t = 0.0
    while time.monotonic() < end:
        t += 0.02
        seen += port.poll(t)
        if cond():
            return True
        time.sleep(0.02)
    return False


def test_a_command_goes_out_typed_and_its_end_comes_back_typed(spawn: Any) -> None:
    sim = spawn(["sim-robot", "--cell", str(FAST_CELL), "--port", "0",
                 "--dashboard-port", "0"])
    cell = load_cell(FAST_CELL)
    poller = RobotPoller(ModbusRobot("127.0.0.1", sim.info["port"], dashboard_port=None,
                                     pc_watchdog_ms=0))
    port = RobotPort(cell, BusRobot(poller))
    poller.start()
    try:
        seen: list[Any] = []
        assert _poll_until(port, lambda: port.health().ready, seen), port.health()
        port.position = 1
        port.apply(RobotCommand("execute", "T1"))
        cmd = [r for r in port.records if r["kind"] == "robot_command"]
        # journaled before anything is handed over: its CMD_SEQ and program are known
        assert len(cmd) == 1 and cmd[0]["program"] == 1 and isinstance(cmd[0]["seq"], int)
        for act in port.take_io():
            act()
        assert _poll_until(port, lambda: any(isinstance(e, RobotFinished) for e in seen),
                           seen), seen
        assert all(isinstance(e, ROBOT_STATUS) for e in seen)
        done = next(e for e in seen if isinstance(e, RobotFinished))
        assert done.task == "T1"
        written = [r for r in port.records if r["kind"] == "robot_written"]
        assert [w["seq"] for w in written] == [cmd[0]["seq"]]  # the seq journaled went out
        port.apply(RobotCommand("home", None))
        for act in port.take_io():
            act()
        assert _poll_until(port, lambda: any(isinstance(e, RobotHomed) for e in seen), seen)
    finally:
        poller.stop()
