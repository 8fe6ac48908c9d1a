"""The robot poller writes a submitted command at once (issue 21, DESIGN §9: panel button →
robot command within one scan), over Modbus TCP to `cellctl sim-robot`: between two read ticks
the command's two writes (129–131, then CMD_SEQ alone) go out with no read before them, on
the state the last tick read; and a command submitted while the poller is inside a read tick
is written as soon as that tick ends, not at the next one. The tick is made long (2 s) so
that the order is the point, not the timing."""

from __future__ import annotations

import asyncio
import threading
import time
from pathlib import Path
from typing import Any

import pytest

from cellctl.runtime.ports.robot_poller import RobotPoller
from cellctl.runtime.sim.buscell import SimProcess
from drivers import ur_registers as ur
from drivers.robot_modbus import ModbusRobot
from drivers.robot_ops import Execute

PAPER = Path(__file__).resolve().parents[2] / "examples" / "paper_cell.toml"
TICK_S = 2.0
pytestmark = pytest.mark.timeout(120)


def _until(cond: Any, timeout: float) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.002)
    return False


@pytest.fixture()
def poller(tmp_path: Path):
    robot = SimProcess(["sim-robot", "--cell", str(PAPER), "--port", "0", "--dashboard-port", "0"],
                  tmp_path)
    driver = ModbusRobot("127.0.0.1", robot.info["port"],
                         dashboard_port=robot.info["dashboard_port"], program="cellctl.urp")
    p = RobotPoller(driver, period_s=TICK_S)
    wire: list[tuple[str, int]] = []
    read, write = driver._read, driver._write

    async def logged_read(addr: int, count: int) -> list[int]:
        wire.append(("read", addr))
        return await read(addr, count)

    async def logged_write(addr: int, values: list[int]) -> None:
        wire.append(("write", addr))
        await write(addr, values)
    driver._read, driver._write = logged_read, logged_write  # type: ignore[method-assign]
    p.start()
    try:
        assert _until(lambda: p.state.connected and p.state.ok, 30.0), p.state
        yield p, wire
    finally:
        p.stop()
        robot.stop()


def _execute(p: RobotPoller, program: int) -> int:
    seq = p.next_seq()
    p.submit([Execute(program, 1, seq)])
    return seq


def _finished(p: RobotPoller) -> bool:
    return p.driver.inflight is None and not p.state.busy


def test_a_command_between_ticks_is_written_without_a_read(poller) -> None:
    p, wire = poller
    writes = len(p.written_log)
    assert _until(lambda: wire and wire[-1] == ("read", ur.HANDSHAKE_FIRST)
                  or len(wire) > 3 and wire[-1][0] == "read", 5.0)
    time.sleep(0.05)  # a tick's reads are over: the next tick is ~2 s away
    mark = len(wire)
    seq = _execute(p, 1)
    assert _until(lambda: len(p.written_log) > writes, TICK_S * 0.6), wire[mark:]
    assert p.written_log[-1][0] == seq
    sent = wire[mark:mark + 2]
    assert sent == [("write", ur.CMD_CODE), ("write", ur.CMD_SEQ)], wire[mark:]
    assert _until(lambda: _finished(p), 30.0)  # the robot ran it (its own polls)


def test_a_command_submitted_during_a_tick_waits_only_for_that_tick(poller) -> None:
    p, wire = poller
    assert _until(lambda: _finished(p), 30.0)
    inside, release = threading.Event(), threading.Event()
    scan = p.driver.scan

    async def slow_scan() -> Any:  # a tick that takes a while (a slow reply, a reconnect)
        inside.set()
        while not release.is_set():
            await asyncio.sleep(0.005)
        return await scan()
    p.driver.scan = slow_scan  # type: ignore[method-assign]
    try:
        assert inside.wait(TICK_S * 3)
        writes = len(p.written_log)
        seq = _execute(p, 2)  # arrives while the poller is inside its tick
        time.sleep(0.05)
        release.set()
        ended = time.monotonic()
        assert _until(lambda: len(p.written_log) > writes, TICK_S * 0.6), wire[-6:]
        assert p.written_log[-1][0] == seq
        assert p.written_log[-1][1] - ended < TICK_S * 0.6  # not at the next tick
    finally:
        p.driver.scan = scan  # type: ignore[method-assign]
        release.set()
