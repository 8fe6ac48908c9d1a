"""The panel driver's CAN back-end (DESIGN §7.2, §8): `PanelDriver` over a python-can bus, on
threads of its own, never the scan's.

The link's reader receives and reopens with back-off (panel_link.py); a worker here runs the
driver's logic on every frame and controller-side item it queues, and ticks every 20 ms
(NMT, heartbeat supervision, replies, display and LEDs); a timer sends the controller's
heartbeat every 200 ms whatever the controller is doing (panel_heartbeat.py); the SDO set-up
has its own thread (panel_sdo.py). The controller-facing methods only queue, so they never
block; `poll` drains what the threads queued.
"""

from __future__ import annotations

import queue
import threading
import time
from collections.abc import Callable, Iterable
from typing import Any

from drivers.panel import Item, PanelDriver, driver_options
from drivers.panel_codec import HEARTBEAT_PERIOD_S
from drivers.panel_heartbeat import HeartbeatTimer
from drivers.panel_keypad import KeypadConfig
from drivers.panel_link import BusFactory, Link, PanelLink, bus_options, open_bus

WORKER_TICK_S = 0.02


class CanPanel(PanelDriver):
    """One panel node on one python-can bus; `factory` opens (and reopens) the bus."""

    def __init__(self, factory: BusFactory, task_numbers: Iterable[int], node: int = 0x15,
                 controller: int = 0x01, heartbeat_timeout_s: float = 1.0,
                 clock: Callable[[], float] = time.monotonic, *,
                 reopen_when_silent: bool = False, sdo_setup: bool = True,
                 heartbeat_period_s: float = HEARTBEAT_PERIOD_S,
                 panel_heartbeat_ms: int = round(HEARTBEAT_PERIOD_S * 1000),
                 keypad: KeypadConfig | None = None) -> None:
        self.factory = factory
        self._inbox: queue.SimpleQueue[Item] = queue.SimpleQueue()
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self._start_lock = threading.Lock()
        super().__init__(task_numbers, node, controller, heartbeat_timeout_s, clock,
                         reopen_when_silent=reopen_when_silent, sdo_setup=sdo_setup,
                         heartbeat_period_s=heartbeat_period_s,
                         panel_heartbeat_ms=panel_heartbeat_ms, keypad=keypad)
        self._heartbeat_timer = HeartbeatTimer(self._can, *self._heartbeat_out,
                                               self.heartbeat_period_s)

    @classmethod
    def from_cell(cls, cell: Any, clock: Callable[[], float] = time.monotonic,
                  **overrides: Any) -> CanPanel:
        """From a cell (its raw `[panel]` table and its task numbers)."""
        opts = bus_options(cell.panel or {})
        kw = driver_options(cell)
        kw["reopen_when_silent"] = opts.get("interface") == "socketcand"
        kw.update(overrides)
        numbers = [t.number for t in cell.tasks.values()]
        return cls(lambda: open_bus(opts), numbers, clock=clock, **kw)

    # --- the back-end's internals ------------------------------------------------------------
    def _make_link(self) -> Link:
        self._can = PanelLink(self.factory, self._counters,
                              lambda m: self._inbox.put(("frame", m)))
        return self._can

    def _start_io(self) -> None:
        with self._start_lock:
            if self._threads or self._stop.is_set():
                return
            self._started = self.clock()
            self._can.start()
            self._heartbeat_timer.start()
            t = threading.Thread(target=self._work, name="panel-worker", daemon=True)
            t.start()
            self._threads.append(t)

    def _stop_io(self) -> None:
        self._stop.set()
        self._inbox.put(("stop",))
        for t in self._threads:
            t.join(timeout=5.0)
        self._heartbeat_timer.join()
        self._setup.join()
        self._can.close()

    def _submit(self, item: Item) -> None:
        self._inbox.put(item)

    def _pump(self, now: float) -> None:
        if not self._threads:
            self.start()

    @property
    def _heartbeat_gap_max_s(self) -> float:
        return self._heartbeat_timer.gap_max_s

    def _work(self) -> None:
        while not self._stop.is_set():
            try:
                item: Item | None = self._inbox.get(timeout=WORKER_TICK_S)
            except queue.Empty:
                item = None
            try:
                while item is not None:
                    if item[0] == "stop":
                        return
                    self._handle(item)
                    try:
                        item = self._inbox.get_nowait()
                    except queue.Empty:
                        item = None
                self._tick(self.clock())
            except Exception as e:  # noqa: BLE001 - the driver must never stop
                self._counters.bump("internal_errors")
                self.log.exception("panel driver error", reason=str(e))
