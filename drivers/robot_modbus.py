"""The UR10e back-end of the robot driver: Modbus TCP (pymodbus asyncio client) + Dashboard.

The same back-end talks to the real robot and to `cellctl sim-robot`. pymodbus' own automatic
reconnect is switched off: the driver reconnects itself with backoff so that it can read the
handshake back (132–136) as the first request on every new connection.

The Dashboard runs beside the scan as a background task (`ur_supervisor`): it says which stop
a fault is, whether the cell program plays (a new execute waits for PLAYING), and carries out
the cell's recovery policy (`autoplay`, `auto_unlock`, `auto_power_on`, all off by default).
A slow or dead Dashboard never holds up `scan()`; `start()` waits for its first answer for a
bounded time only.
"""

from __future__ import annotations

import asyncio
import contextlib
import time
from collections.abc import Callable, Mapping
from typing import Any

from pymodbus.client import AsyncModbusTcpClient
from pymodbus.exceptions import ModbusException

from drivers.robot import LinkError, RobotDriver
from drivers.robot_events import RobotState
from drivers.ur_dashboard import DashboardClient
from drivers.ur_supervisor import DashboardSupervisor, Policy

START_WAIT_S = 3.0  # start() waits this long at most for the Dashboard's first answer


class ModbusRobot(RobotDriver):
    """A UR10e (or its simulator) at host:port, Dashboard at host:dashboard_port."""

    def __init__(self, host: str, port: int = 502, dashboard_port: int | None = 29999,
                 unit_id: int = 1, timeout: float = 0.5, program: str | None = None,
                 autoplay: bool = False, auto_unlock: bool = False,
                 auto_power_on: bool = False, pc_watchdog_ms: int = 1000,
                 dashboard_timeout_s: float = 1.0, speed: float = 1.0,
                 clock: Callable[[], float] = time.monotonic) -> None:
        super().__init__(clock=clock, name="robot.modbus", pc_watchdog_ms=pc_watchdog_ms,
                         speed=speed)
        self.host = host
        self.port = port
        self.unit_id = unit_id
        self.timeout = timeout
        self.program_name = program
        self.policy = Policy(program, autoplay, auto_unlock, auto_power_on)
        self.supervisor = (DashboardSupervisor(
            DashboardClient(host, dashboard_port, timeout=dashboard_timeout_s), self.policy,
            self, clock) if dashboard_port else None)
        self._supervising: asyncio.Task[None] | None = None
        self._seen: tuple[object, ...] = ()
        self._client: AsyncModbusTcpClient | None = None

    @classmethod
    def from_cell(cls, robot: Mapping[str, Any], clock: Callable[[], float] = time.monotonic,
                  **overrides: Any) -> ModbusRobot:
        """From a cell file's raw `[robot]` table (recovery permissions default to off)."""
        kw: dict[str, Any] = {
            "host": robot.get("host", "127.0.0.1"),
            "port": int(robot.get("modbus_port", 502)),
            "dashboard_port": int(robot.get("dashboard_port", 29999)),
            "unit_id": int(robot.get("unit_id", 1)),
            "program": robot.get("program"),  # e.g. "cellctl.urp"; None: any program playing
            "autoplay": bool(robot.get("autoplay", False)),
            "auto_unlock": bool(robot.get("auto_unlock", False)),
            "auto_power_on": bool(robot.get("auto_power_on", False)),
            "pc_watchdog_ms": int(robot.get("pc_watchdog_ms", 1000)),
            "dashboard_timeout_s": float(robot.get("dashboard_timeout_s", 1.0)),
        }
        kw.update(overrides)
        return cls(clock=clock, **kw)

    @property
    def autoplay(self) -> bool:
        return self.policy.autoplay

    @property
    def dashboard(self) -> DashboardClient | None:
        return self.supervisor.client if self.supervisor else None

    @property
    def program_faults(self) -> tuple[str, ...]:
        """The Dashboard's reasons the robot cannot work (program, stop, Local mode, …)."""
        return self.supervisor.faults if self.supervisor else ()

    async def _before_start(self) -> None:
        """Start-up: the Dashboard supervisor's first round (Remote Control, the program
        PLAYING — played if the cell allows), waited for a bounded time; then the first
        Modbus scan (`start`). Never hangs on a dead robot: the scan goes on reconnecting."""
        sup = self.supervisor
        if sup is not None:
            self._supervise()
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(sup.first_round.wait(), START_WAIT_S)

    def _supervise(self) -> None:
        if self.supervisor is not None and (self._supervising is None
                                            or self._supervising.done()):
            self._supervising = asyncio.create_task(self.supervisor.run())

    async def check_program(self) -> bool:
        """One Dashboard round now; True when it leaves nothing against the robot."""
        if self.supervisor is None:
            return True
        await self.supervisor.check()
        return not self.supervisor.faults

    def _after_scan(self, state: RobotState) -> None:
        """A change of the robot's state wakes the Dashboard supervisor, which runs in the
        background (a slow Dashboard never holds up the scan)."""
        sup = self.supervisor
        if sup is None:
            return
        self._supervise()
        self._note_stops(state)
        seen = (state.connected, state.mode, state.protective_stop, state.emergency_stop,
                self.program_alive, bool(state.faults))
        if seen != self._seen:
            self._seen = seen
            sup.wake()

    async def _after_connect(self) -> None:
        if self.supervisor is not None:
            self.supervisor.wake()

    async def _open(self) -> None:
        await self._close()
        client = AsyncModbusTcpClient(self.host, port=self.port, timeout=self.timeout,
                                      retries=0, reconnect_delay=0)
        try:
            ok = await asyncio.wait_for(client.connect(), self.timeout * 2)
        except (TimeoutError, OSError, ModbusException) as e:
            client.close()
            raise LinkError(f"cannot connect to {self.host}:{self.port}: {e}") from e
        if not ok:
            client.close()
            raise LinkError(f"cannot connect to {self.host}:{self.port}")
        self._client = client

    async def _close(self) -> None:
        if self._client is not None:
            self._client.close()
            self._client = None

    async def close(self) -> None:
        task, self._supervising = self._supervising, None
        if task is not None and not task.done():
            task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await task
        await super().close()
        if self.dashboard is not None:
            await self.dashboard.close()

    async def _read(self, addr: int, count: int) -> list[int]:
        client = self._require()
        self.counters["requests"] += 1
        try:
            rr = await client.read_holding_registers(addr, count=count, device_id=self.unit_id)
        except (ModbusException, OSError, TimeoutError) as e:
            raise LinkError(f"read {addr}+{count}: {e}") from e
        if rr.isError():
            raise LinkError(f"read {addr}+{count}: exception response {rr}")
        regs = list(rr.registers)
        if len(regs) != count or not all(isinstance(v, int) and 0 <= v <= 0xFFFF
                                         for v in regs):
            self.counters["malformed"] = self.counters.get("malformed", 0) + 1
            raise LinkError(f"malformed reply: read {addr}+{count} answered "
                            f"{len(regs)} register(s)")
        return regs

    async def _write(self, addr: int, values: list[int]) -> None:
        client = self._require()
        self.counters["requests"] += 1
        try:
            rr = await client.write_registers(addr, values, device_id=self.unit_id)
        except (ModbusException, OSError, TimeoutError) as e:
            raise LinkError(f"write {addr}: {e}") from e
        if rr.isError():
            raise LinkError(f"write {addr}: exception response {rr}")

    def _require(self) -> AsyncModbusTcpClient:
        if self._client is None or not self._client.connected:
            raise LinkError("not connected")
        return self._client
