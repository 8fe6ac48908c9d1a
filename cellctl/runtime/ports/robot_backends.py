"""The robot port's two back-ends: the driver on its poller thread (the buses), or the same
driver over the in-process link on the virtual clock (`cellctl sim`).

Both run the one `RobotDriver` handshake (DESIGN §7.1); the port above cannot tell them
apart. The bus back-end only moves values through the poller's memory (the scan never
touches a socket); the in-process one runs the driver's scan to its end at once, since the
simulated robot behind it answers in no time.
"""

from __future__ import annotations

from collections.abc import Callable

from cellctl.runtime.ports.robot_poller import RobotPoller
from cellctl.runtime.ports.robot_port import RobotBackend, Seen
from drivers.robot_events import CommandFinished, RobotState
from drivers.robot_local import LocalRobot, run_sync
from drivers.robot_ops import RobotOp, Withdraw

STALE_S = 3.0  # the robot's state older than this: the robot is not ready, and says why


class BusRobot(RobotBackend):
    """The driver on the robot poller's I/O thread (`RobotPoller`)."""

    def __init__(self, poller: RobotPoller) -> None:
        self.poller = poller

    def take(self, now: float) -> tuple[RobotState, list[Seen]]:
        self.poller.beat()  # PC_HEARTBEAT: the scan runs (never behind a commit)
        state, events = self.poller.take()
        return state, [(now, e, state) for e in events]

    def submit(self, op: RobotOp) -> None:
        self.poller.submit([op])

    def next_seq(self) -> int | None:
        return self.poller.next_seq()

    def stale(self) -> str | None:
        age = self.poller.age
        if age > STALE_S and self.poller.started.is_set():  # the poller stopped publishing
            return f"robot state {age:.1f} s old (robot I/O not answering)"
        return None


class InProcessRobot(RobotBackend):
    """The driver over the in-process link to the simulated robot, on the world's clock.

    `finished_at` is when the model ended its last program (a task's end is stamped then, as
    the scan that sees it may come later on a coarse period); `model_busy` says the program
    model runs; `next_change` when the model next changes by itself."""

    def __init__(self, driver: LocalRobot, clock: Callable[[], float],
                 finished_at: Callable[[], float], model_busy: Callable[[], bool],
                 next_change: Callable[[], float | None]) -> None:
        self.driver = driver
        self.clock = clock
        self.finished_at = finished_at
        self.model_busy = model_busy
        self.next_change = next_change
        self._submitted = False

    def scan(self) -> list[Seen]:
        """One scan of the driver's handshake at the world's time, run to its end at once."""
        run_sync(self.driver.scan())
        state, now = self.driver.state, self.clock()
        return [(min(now, self.finished_at()) if isinstance(e, CommandFinished) else now,
                 e, state) for e in self.driver.drain_events()]

    def take(self, now: float) -> tuple[RobotState, list[Seen]]:
        seen = self.scan()
        return self.driver.state, seen

    def submit(self, op: RobotOp) -> None:
        self.driver.apply(op)
        self._submitted = True

    def settle(self) -> list[Seen]:
        """Written, then read back at once: the model answers in no time."""
        if not self._submitted:
            return []
        self._submitted = False
        return self.scan() + self.scan()

    def withdraw(self, reason: str) -> list[Seen]:
        self.driver.apply(Withdraw(reason))
        return self.scan()

    def next_event(self, now: float) -> float | None:
        """The model's next change, or the next scan while the handshake is under way (a
        command to write or to see taken, a fault about to clear)."""
        times = [t for t in (self.next_change(),) if t is not None]
        if self.driver.pending.settling or (self.model_busy() and not self.driver.state.ok):
            times.append(now)
        return min(times) if times else None
