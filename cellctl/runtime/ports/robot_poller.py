"""The robot poller: the UR10e driver on an I/O thread of its own (DESIGN §8).

The scan never touches a socket: it hands its robot operations to `submit` (a thread-safe
queue; the poller wakes at once, so a command reaches the wire within the scan that decided
it) and reads `take()` — the latest state image and the events since the last scan. The
poller runs the driver's own asyncio handshake scan at a fixed rate on its own event loop, so
a connect attempt, a Modbus timeout or a slow Dashboard delays only this thread. What the
driver wrote comes back among its events (`CommandWritten`, with its CMD_SEQ) for the journal.
"""

from __future__ import annotations

import asyncio
import contextlib
import threading
import time
from collections import deque
from collections.abc import Callable
from typing import Any

from cellctl import logs
from drivers.robot import RobotDriver
from drivers.robot_events import CommandWritten, Pending, RobotEvent, RobotState
from drivers.robot_ops import RobotOp

POLL_PERIOD_S = 0.02  # the script polls every 20 ms: nothing new comes faster
RESTART_FIRST_S = 0.1
RESTART_MAX_S = 5.0
START_TIMEOUT_S = 10.0
_log = logs.get_logger("cellctl.runtime.ports.robot_poller", agent="robot")


class RobotPoller:
    """Runs `driver` on a thread; the scan talks to it only through memory."""

    def __init__(self, driver: RobotDriver, period_s: float = POLL_PERIOD_S,
                 before_start: Callable[[RobotDriver], Any] | None = None) -> None:
        self.driver = driver
        self.period_s = period_s
        self.before_start = before_start  # an async hook run on the poller's loop (resume)
        self._ops: deque[RobotOp] = deque()
        self._events: deque[RobotEvent] = deque()
        self._state = RobotState(faults=("robot poller not started",))
        self._pending = Pending()
        self._lock = threading.Lock()
        self._loop: asyncio.AbstractEventLoop | None = None
        self._wake: asyncio.Event | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._beats = 0  # the scan's beats: the driver writes them to PC_HEARTBEAT (138)
        driver.pc_beat = lambda: self._beats
        # (CMD_SEQ, monotonic time) of the last writes, for the bench's press -> command figure
        self.written_log: deque[tuple[int, float]] = deque(maxlen=1000)
        self.started = threading.Event()
        self.error: str | None = None
        self.published_at = time.monotonic()
        self.restarts = 0
        self.faults_caught = 0

    # the scan's side --------------------------------------------------------------------
    def submit(self, ops: list[RobotOp]) -> None:
        if not ops:
            return
        with self._lock:
            self._ops.extend(ops)
        self._wakeup()

    def _wakeup(self) -> None:
        loop, wake = self._loop, self._wake
        if loop is not None and wake is not None:
            with contextlib.suppress(RuntimeError):  # the loop closed on the way out
                loop.call_soon_threadsafe(wake.set)

    def beat(self) -> None:
        """The scan is alive (called once a scan, never held behind a journal commit): the
        robot's watchdog sees PC_HEARTBEAT move (DESIGN §7.1)."""
        self._beats += 1

    def take(self) -> tuple[RobotState, list[RobotEvent]]:
        with self._lock:
            events = list(self._events)
            self._events.clear()
            return self._state, events

    @property
    def state(self) -> RobotState:
        with self._lock:
            return self._state

    @property
    def pending(self) -> Pending:
        """The driver's handshake as last published (`RobotDriver.pending`, read-only)."""
        with self._lock:
            return self._pending

    @property
    def alive(self) -> bool:
        """The I/O thread runs (its loop is restarted with back-off if it dies)."""
        return self._thread is not None and self._thread.is_alive()

    @property
    def stopping(self) -> bool:
        """The poller was asked to stop (its hooks give up waiting)."""
        return self._stop.is_set()

    def start(self) -> None:
        self._thread = threading.Thread(target=self._run, name="cellctl-robot-io", daemon=True)
        self._thread.start()

    def stop(self, timeout: float = 5.0) -> None:
        self._stop.set()
        self._wakeup()
        if self._thread is not None:
            self._thread.join(timeout)

    def flush(self, timeout: float = 2.0) -> bool:
        """Wait (off the scan: shutdown only) until every submitted op has been applied."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            with self._lock:
                if not self._ops:
                    return True
            time.sleep(0.005)
        return False

    # the I/O thread ---------------------------------------------------------------------
    def _run(self) -> None:
        """The poller's life: its loop run again with back-off whenever it dies (DESIGN §8:
        supervised I/O), until `stop`."""
        backoff = RESTART_FIRST_S
        while not self._stop.is_set():
            loop = asyncio.new_event_loop()
            try:
                loop.run_until_complete(self._main())
                return
            except Exception as e:  # noqa: BLE001 - reported as a robot fault, never a crash
                self.restarts += 1
                why = f"robot poller died: {type(e).__name__}: {e}"
                _log.exception("robot poller died; restarting", reason=why, backoff=backoff)
                with self._lock:
                    self._state = RobotState(faults=(why,))
            finally:
                with contextlib.suppress(Exception):
                    loop.run_until_complete(self.driver.close())
                self._loop = None
                loop.close()
            self._stop.wait(backoff)
            backoff = min(RESTART_MAX_S, backoff * 2)

    @property
    def age(self) -> float:
        """Seconds since the poller last published the robot's state (its liveness)."""
        return time.monotonic() - self.published_at

    async def _main(self) -> None:
        self._loop = asyncio.get_running_loop()
        self._wake = asyncio.Event()
        if self.before_start is not None:
            await self.before_start(self.driver)
        try:
            await asyncio.wait_for(self.driver.start(), START_TIMEOUT_S)
        except (TimeoutError, OSError) as e:
            _log.warning("robot start-up check timed out", reason=str(e))
        self._publish()
        self.started.set()
        while not self._stop.is_set():
            self._apply()
            try:
                await self.driver.scan()
            except Exception as e:  # noqa: BLE001 - a driver bug never ends this thread
                self.faults_caught += 1
                _log.exception("robot driver scan failed", reason=f"{type(e).__name__}: {e}")
                await asyncio.sleep(self.period_s)
            self._publish()
            self._wake.clear()
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self._wake.wait(), self.period_s)

    def next_seq(self) -> int:
        """The driver's next CMD_SEQ (`RobotDriver.next_seq`), for the scan to journal."""
        return self.driver.next_seq()

    def _apply(self) -> None:
        with self._lock:
            ops, self._ops = list(self._ops), deque()
        for op in ops:
            self.driver.apply(op)

    def _publish(self) -> None:
        events = self.driver.drain_events()
        for e in events:
            if isinstance(e, CommandWritten):
                self.written_log.append((e.seq, time.monotonic()))
        with self._lock:
            self._state = self.driver.state
            self._pending = self.driver.pending
            self._events.extend(events)
            self.published_at = time.monotonic()
