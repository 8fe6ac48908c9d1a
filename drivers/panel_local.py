"""The in-process back-end of the panel driver: `PanelDriver`'s logic fed by a panel node in
the same process, on the driver's (injected) clock — no thread, no sleep, no socket.

`cellctl sim` puts the simulated panel node of sim_bus behind this link, so the driver's
button decoding, duplicates, implicit tasks, replies, NMT and heartbeat supervision run in
virtual time exactly as over CAN (DESIGN §8: the same drivers' logic in `sim`, `demo` and
`run`). Nothing here knows the node (DESIGN §2: drivers never import sim_bus): the far end
is any `PanelPeer` — `receive(msg, now)` for a frame from the controller, `step(now)` for its
own timers — built by the caller from the `send` this link gives it.

Frames wait in a queue each way and are delivered in order by `poll` (and by every
controller-side call, as the CAN back-end's worker handles an item at once): never from
inside another delivery, so the logic is never re-entered. The controller's heartbeat goes
out every 200 ms of the clock. The SDO set-up runs in the step instead of on a thread: while
it runs, its requests reach the node at once and the node's answers go straight to canopen's
SDO client (as the CAN link feeds them), so the client never waits — unless the node keeps
silent (a stopped node), when it waits its own timeout in real time and the set-up is
counted as not taken, as over CAN.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable, Iterable
from typing import Any, Protocol

import can

from drivers.panel import Item, PanelDriver, driver_options
from drivers.panel_codec import HEARTBEAT_PERIOD_S
from drivers.panel_events import Counters
from drivers.panel_keypad import KeypadConfig
from drivers.panel_link import Link, LinkNetwork

PeerSend = Callable[[int, bytes], None]  # (arbitration id, data): the peer's frame out
MAX_ROUNDS = 100  # frames bouncing back and forth in one step: a hang guard


class PanelPeer(Protocol):
    """The far end of the in-process link: a panel node."""

    def receive(self, msg: can.Message, now: float) -> None: ...
    def step(self, now: float) -> None: ...


class LocalLink:
    """Both directions of an in-process CAN link (the driver's `Link`); `connected = False`
    cuts it (frames each way are lost, as on an unplugged cable)."""

    def __init__(self, counters: Counters) -> None:
        self.counters = counters
        self.network = LinkNetwork(self.send)
        self.direct_ids: frozenset[int] = frozenset()
        self.reason = "open"
        self.tx_full = False
        self.connected = True
        self.to_peer: deque[tuple[int, bytes]] = deque()
        self.to_driver: deque[tuple[int, bytes]] = deque()
        self.at_once: PeerSend | None = None  # the peer's receive, for the SDO set-up's requests
        self.now: Callable[[], float] = time.monotonic

    @property
    def up(self) -> bool:
        return True  # the process's own memory: the link itself never breaks

    def send(self, arbitration_id: int, data: bytes) -> bool:
        """A frame from the driver (NMT, heartbeat, PDOs) to the peer."""
        self.counters.bump("sent")
        if not self.connected:
            return True
        if self.direct_ids and self.at_once is not None:  # an SDO set-up runs: no queue
            self.at_once(arbitration_id, bytes(data))
        else:
            self.to_peer.append((arbitration_id, bytes(data)))
        return True

    def peer_send(self, arbitration_id: int, data: bytes) -> None:
        """A frame from the peer (its heartbeat, EMCY, button PDOs) to the driver."""
        if not self.connected:
            return
        if arbitration_id in self.direct_ids:  # an SDO answer: to canopen's client at once
            self.counters.bump("frames")
            self.network.notify(arbitration_id, bytes(data), self.now())
        else:
            self.to_driver.append((arbitration_id, bytes(data)))

    def reopen(self, reason: str) -> None:
        self.counters.bump("reopens")  # nothing to reopen in-process

    def restart(self, reason: str) -> None:
        self.counters.bump("restarts")


def message(arbitration_id: int, data: bytes, now: float) -> can.Message:
    return can.Message(arbitration_id=arbitration_id, data=data, is_extended_id=False,
                       timestamp=now)


class LocalPanel(PanelDriver):
    """`PanelDriver` over an in-process link to the peer `peer(send)` builds."""

    def __init__(self, task_numbers: Iterable[int], peer: Callable[[PeerSend], PanelPeer],
                 node: int = 0x15, controller: int = 0x01, heartbeat_timeout_s: float = 1.0,
                 clock: Callable[[], float] = time.monotonic, *,
                 sdo_setup: bool = True, heartbeat_period_s: float = HEARTBEAT_PERIOD_S,
                 panel_heartbeat_ms: int = round(HEARTBEAT_PERIOD_S * 1000),
                 keypad: KeypadConfig | None = None) -> None:
        super().__init__(task_numbers, node, controller, heartbeat_timeout_s, clock,
                         sdo_setup=sdo_setup, heartbeat_period_s=heartbeat_period_s,
                         panel_heartbeat_ms=panel_heartbeat_ms, keypad=keypad)
        self.peer = peer(self._local.peer_send)
        self._local.now = clock
        self._local.at_once = lambda arb, data: self.peer.receive(
            message(arb, data, clock()), clock())
        self._running = False
        self._beat_due = 0.0
        self._beat_last: float | None = None
        self._gap_max = 0.0

    @classmethod
    def from_cell(cls, cell: Any, peer: Callable[[PeerSend], PanelPeer],  # type: ignore[override]
                  clock: Callable[[], float] = time.monotonic, **overrides: Any) -> LocalPanel:
        """From a cell (its raw `[panel]` table and its task numbers); the bus options are
        not used (there is no bus)."""
        kw = driver_options(cell)
        kw.update(overrides)
        return cls([t.number for t in cell.tasks.values()], peer, clock=clock, **kw)

    @property
    def connected(self) -> bool:
        """Whether frames pass (False: the panel unplugged)."""
        return self._local.connected

    @connected.setter
    def connected(self, value: bool) -> None:
        self._local.connected = value

    # --- the back-end's internals ------------------------------------------------------------
    def _make_link(self) -> Link:
        self._local = LocalLink(self._counters)
        return self._local

    def _start_io(self) -> None:
        if not self._running:
            self._running = True
            self._started = self._beat_due = self.clock()

    def _stop_io(self) -> None:
        self._running = False
        self._local.to_peer.clear()
        self._local.to_driver.clear()

    def _submit(self, item: Item) -> None:
        self._guarded(item)
        if self._running:
            self._step(self.clock())

    def _pump(self, now: float) -> None:
        self.start()
        self._step(now)

    @property
    def _heartbeat_gap_max_s(self) -> float:
        return self._gap_max

    def _configure(self) -> None:
        """The SDO set-up, in the step (the node answers each request at once)."""
        if self.sdo_setup and not self._setup.configured:
            self._setup.run()

    # --- one step, in order: the controller's heartbeat, the peer's timers, the logic's tick
    def _step(self, now: float) -> None:
        if now >= self._beat_due:
            self._local.send(*self._heartbeat_out)
            if self._beat_last is not None:
                self._gap_max = max(self._gap_max, now - self._beat_last)
            self._beat_last = now
            self._beat_due += self.heartbeat_period_s  # on its grid; late: a new grid
            if self._beat_due <= now:
                self._beat_due = now + self.heartbeat_period_s
        self._deliver(now)
        self.peer.step(now)
        self._deliver(now)
        self._guarded(None, now)
        self._deliver(now)

    def _deliver(self, now: float) -> None:
        """Every frame queued either way, in order, until none is left."""
        link = self._local
        for _ in range(MAX_ROUNDS):
            if not link.to_peer and not link.to_driver:
                return
            while link.to_peer:
                self.peer.receive(message(*link.to_peer.popleft(), now), now)
            while link.to_driver:
                self._counters.bump("frames")
                self._guarded(("frame", message(*link.to_driver.popleft(), now)))
        self._counters.bump("internal_errors")
        self.log.error("panel frames bounce without end in-process", rounds=MAX_ROUNDS)

    def _guarded(self, item: Item | None, now: float = 0.0) -> None:
        """The logic on one item (or its tick): counted and logged, never raised, as the CAN
        back-end's worker does."""
        try:
            if item is None:
                self._tick(now)
            else:
                self._handle(item)
        except Exception as e:  # noqa: BLE001 - the driver must never stop
            self._counters.bump("internal_errors")
            self.log.exception("panel driver error", reason=str(e))
