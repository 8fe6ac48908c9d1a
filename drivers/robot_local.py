"""The in-process back-end of the robot driver: a register link and a Dashboard answered by a
robot model in the same process, on the driver's (injected) clock.

`cellctl sim` runs the simulated UR10e of sim_bus — the same program model its Modbus server
serves — behind this link, so `RobotDriver`'s handshake (write order, readiness, withdrawal,
fault kinds from the Dashboard) runs in virtual time exactly as it does over TCP. Nothing here
knows the model (DESIGN §2: drivers never import sim_bus): it sees a register device with
`read`/`write` and a Dashboard that answers one command line with one reply line, as UR's
servers do.

Nothing may sleep in virtual time, so the Dashboard is not a background task here: the same
`DashboardSupervisor` as over TCP runs one round inside every scan, before the registers are
read. Its recovery policy is off (the simulated person at the pendant clears stops and presses
play: the model's `operator_plays`); `autoplay` would wait on a withdrawal in real time.
`run_sync` runs a scan to completion without an event loop: nothing on this link awaits I/O.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Coroutine
from typing import Any, Protocol, TypeVar

from drivers.robot import LinkError, RobotDriver
from drivers.ur_dashboard import LOCAL_MODE_REPLY, DashboardClient, LocalModeError
from drivers.ur_supervisor import DashboardSupervisor, Policy

T = TypeVar("T")


class RegisterDevice(Protocol):
    """The far side of the link: UR's register image and the program behind it."""

    def read(self, addr: int, count: int) -> list[int]: ...
    def write(self, addr: int, values: list[int]) -> None: ...


class LocalDashboard(DashboardClient):
    """A Dashboard client whose server answers in-process (`answer(line) -> reply`)."""

    def __init__(self, answer: Callable[[str], str]) -> None:
        super().__init__("in-process", 0)
        self.answer = answer
        self._open = False

    @property
    def connected(self) -> bool:
        return self._open

    async def connect(self) -> None:
        self._open = True
        self.connects += 1

    async def close(self) -> None:
        self._open = False

    async def command(self, line: str) -> str:
        if not self._open:
            await self.connect()
        reply = self.answer(line)
        self.note(line, reply)
        if reply.startswith(LOCAL_MODE_REPLY):
            await self.close()
            raise LocalModeError(f"robot in Local mode, Dashboard refused {line!r}: {reply}")
        return reply


class LocalRobot(RobotDriver):
    """`RobotDriver` over an in-process register device (and its Dashboard, if given)."""

    def __init__(self, device: RegisterDevice, dashboard: Callable[[str], str] | None = None,
                 program: str | None = None,
                 clock: Callable[[], float] = time.monotonic, pc_watchdog_ms: int = 0) -> None:
        # the PC watchdog is off by default here: virtual time skips between scans
        super().__init__(clock=clock, name="robot.local", pc_watchdog_ms=pc_watchdog_ms)
        self.device = device
        self.link_up = True  # tests: False cuts the link
        self._open_link = False
        self.writes: list[tuple[int, list[int]]] = []  # every write request, in order
        self.supervisor = (DashboardSupervisor(LocalDashboard(dashboard), Policy(program),
                                               self, clock) if dashboard else None)

    async def _before_scan(self) -> None:
        """One Dashboard round (which stop, is the program PLAYING) before the handshake."""
        if self.supervisor is not None:
            self._note_stops(self.state)
            await self.supervisor.check()

    async def _open(self) -> None:
        if not self.link_up:
            raise LinkError("in-process link is cut")
        self._open_link = True

    async def _close(self) -> None:
        self._open_link = False

    async def _read(self, addr: int, count: int) -> list[int]:
        self._check()
        return list(self.device.read(addr, count))

    async def _write(self, addr: int, values: list[int]) -> None:
        self._check()
        self.writes.append((addr, list(values)))
        self.device.write(addr, list(values))

    def _check(self) -> None:
        if not (self.link_up and self._open_link):
            raise LinkError("in-process link is down")


def run_sync(coro: Coroutine[Any, Any, T]) -> T:
    """Run a coroutine of this link to its end at once (no event loop, no waiting)."""
    try:
        coro.send(None)
    except StopIteration as done:
        return done.value  # type: ignore[no-any-return]
    coro.close()
    raise RuntimeError("the in-process robot link waited on I/O")
