"""The panel driver's CAN link: a python-can bus opened from the cell file's `[panel]`, read by
its own thread, reopened with back-off when it breaks, and a `canopen` Network on top of it.

python-can's socketcand client has traits nobody above this module may inherit (DESIGN §7.3,
§10): a closed hub makes `recv` spin and return None (a `can.Notifier` — which
`canopen.Network.connect` starts — would burn a core on it), `send` raises a plain
BrokenPipeError, and connecting to nothing retries for 10 s. So the Network is never
`connect`ed: the reader thread here feeds it, notices a `recv` that spins (the thread's CPU
time keeps pace with the wall clock) and reopens; a hub's port is probed before a
socketcand bus is opened. A full transmit queue (a SocketCAN bus where no node acknowledges)
is a different thing: reported once, never a reconnect loop.
"""

from __future__ import annotations

import errno
import socket
import threading
import time
from collections.abc import Callable, Mapping
from typing import Any, Protocol

import can
import canopen

from cellctl.logs import get_logger
from drivers.panel_contract import DRIVER_KEYS
from drivers.panel_events import Counters

PROBE_TIMEOUT_S = 0.2
RECV_TIMEOUT_S = 0.05
SPIN_CPU_SHARE = 0.1  # a recv that returned nothing but used this share of its wall time spins
# (a blocked recv uses next to none; 0.1, not more, so a spinning reader on a loaded machine,
# which gets a small share of a core, is still seen)
SPINS_TO_DROP = 2
REOPEN_FIRST_S = 0.25
REOPEN_MAX_S = 4.0

log = get_logger("cellctl.drivers.panel", agent="human")

BusFactory = Callable[[], can.BusABC]
OnFrame = Callable[[can.Message], None]


def bus_options(panel: Mapping[str, Any]) -> dict[str, Any]:
    """The can.Bus keyword arguments from a raw `[panel]` table."""
    opts = {k: v for k, v in panel.items() if k not in DRIVER_KEYS}
    opts.setdefault("interface", "socketcan")
    opts.setdefault("channel", "can0")
    return opts


def open_bus(options: Mapping[str, Any]) -> can.BusABC:
    """can.Bus(**options), probing a socketcand hub first so a missing one fails at once."""
    opts = dict(options)
    if opts.get("interface") == "socketcand":
        host, port = opts.get("host", "127.0.0.1"), int(opts.get("port", 29536))
        opts["port"] = port
        # python-can's TCP_NODELAY/QUICKACK: a frame is never held back by Nagle's algorithm
        # behind an unacknowledged one (the bench saw presses wait 10-35 ms for that)
        opts.setdefault("tcp_tune", True)
        with socket.create_connection((host, port), timeout=PROBE_TIMEOUT_S):
            pass
    return can.Bus(**opts)


def is_tx_full(e: BaseException) -> bool:
    """A send refused because the controller's transmit queue is full (nobody acknowledges)."""
    code = getattr(e, "error_code", None)
    text = str(e).lower()
    return isinstance(e, can.CanError) and (
        code == errno.ENOBUFS or "no buffer space" in text or "transmit buffer full" in text)


class Link(Protocol):
    """What the panel driver's logic needs of its transport (any back-end's link)."""

    network: canopen.Network  # canopen's NMT master, EMCY consumer and SDO client sit on it
    direct_ids: frozenset[int]  # ids fed to canopen at once (SDO answers while one runs)
    reason: str  # why the link is not up ("open" when it is)
    tx_full: bool  # sends refused: nobody acknowledges

    @property
    def up(self) -> bool: ...
    def send(self, arbitration_id: int, data: bytes) -> bool: ...
    def reopen(self, reason: str) -> None: ...
    def restart(self, reason: str) -> None: ...


class LinkNetwork(canopen.Network):
    """A canopen Network whose every send (NMT, SDO, ours) goes through a link's `send`."""

    def __init__(self, send: Callable[[int, bytes], bool]) -> None:
        super().__init__()
        self.sink = send

    def send_message(self, can_id: int, data: bytes, remote: bool = False) -> None:
        self.sink(can_id, bytes(data))


class PanelLink:
    """A python-can bus that survives its transport: errors are counted, never raised (the
    CAN back-end's `Link`)."""

    def __init__(self, factory: BusFactory, counters: Counters, on_frame: OnFrame,
                 direct_ids: frozenset[int] = frozenset()) -> None:
        self.factory = factory
        self.counters = counters
        self.on_frame = on_frame
        self.direct_ids = direct_ids  # fed to canopen from the reader (SDO while a transfer runs)
        self.network = LinkNetwork(self.send)
        self.reason = "not opened yet"
        self.tx_full = False
        self._bus: can.BusABC | None = None
        self._broken: str | None = None
        self._reopen: str | None = None  # a fresh connection asked for (silent panel)
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._backoff = REOPEN_FIRST_S

    @property
    def up(self) -> bool:
        return self._bus is not None and self._broken is None

    def start(self) -> None:
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name="panel-rx", daemon=True)
            self._thread.start()

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=5.0)
        self._close_bus()

    def reopen(self, reason: str) -> None:
        """Ask the reader for a fresh connection to the bus, made before the old one is
        broken: the heartbeat never waits for it (a silent panel is no broken bus)."""
        if self._broken is None and self._bus is not None and self._reopen is None:
            self.counters.bump("reopens")
            self._reopen = reason

    def restart(self, reason: str) -> None:
        """Restart the interface (bus-off): closed now, opened again by the reader after its
        back-off, which doubles while the bus cannot be opened."""
        if self._broken is None and self._bus is not None:
            self.counters.bump("restarts")
            self._broken = reason

    def send(self, arbitration_id: int, data: bytes) -> bool:
        """Send one frame from any thread; False (counted) when it did not go out."""
        bus = self._bus
        if bus is None or self._broken is not None:
            self.counters.bump("send_skipped")
            return False
        msg = can.Message(arbitration_id=arbitration_id, data=data, is_extended_id=False)
        try:
            with self.network.send_lock:
                bus.send(msg, timeout=0.05)
        except Exception as e:  # noqa: BLE001 - BrokenPipeError, CanError, OSError alike
            self._send_failed(e, bus)
            return False
        self.counters.bump("sent")
        if self.tx_full:
            self.tx_full = False
            log.info("panel bus transmit queue drained")
        return True

    def _send_failed(self, e: Exception, bus: can.BusABC) -> None:
        if is_tx_full(e):
            self.counters.bump("tx_full")
            if not self.tx_full:
                self.tx_full = True
                self.counters.bump("tx_full_reports")
                self.reason = ("CAN transmit queue full: no node acknowledges on the bus "
                               f"({type(e).__name__}: {e})")
                log.warning("panel bus transmit queue full", reason=self.reason)
            return
        self.counters.bump("send_errors")
        if self._broken is None and self._bus is bus:  # not a bus already replaced
            self._broken = f"send failed: {type(e).__name__}: {e}"

    # --- the reader thread ---------------------------------------------------------------
    def _run(self) -> None:
        spins = 0
        while not self._stop.is_set():
            if self._bus is None:
                if not self._open():
                    self._stop.wait(self._backoff)
                    self._backoff = min(REOPEN_MAX_S, self._backoff * 2)
                continue
            if self._broken is not None:
                self._drop(self._broken)
                continue
            if self._reopen is not None:
                self._swap(self._reopen)
                continue
            t0, c0 = time.monotonic(), time.thread_time()
            try:
                msg = self._bus.recv(timeout=RECV_TIMEOUT_S)
            except Exception as e:  # noqa: BLE001 - a parse error or a dead socket
                self.counters.bump("receive_errors")
                self._drop(f"receive failed: {type(e).__name__}: {e}")
                continue
            if msg is None:
                wall, cpu = time.monotonic() - t0, time.thread_time() - c0
                spins = spins + 1 if wall > 0.5 * RECV_TIMEOUT_S and cpu > SPIN_CPU_SHARE * wall \
                    else 0
                if spins >= SPINS_TO_DROP:
                    spins = 0
                    self.counters.bump("spins")
                    self._drop("the bus returns nothing at once (its connection is closed)")
                continue
            spins = 0
            self._deliver(msg)

    def _deliver(self, msg: can.Message) -> None:
        self.counters.bump("frames")
        try:
            if msg.arbitration_id in self.direct_ids and not msg.is_extended_id:
                self.network.notify(msg.arbitration_id, msg.data, msg.timestamp)
            else:
                self.on_frame(msg)
        except Exception as e:  # noqa: BLE001 - a bad frame never stops the reader
            self.counters.bump("internal_errors")
            log.exception("panel frame handling failed", reason=str(e))

    def _open(self) -> bool:
        try:
            bus = self.factory()
        except Exception as e:  # noqa: BLE001 - python-can raises many kinds; all mean "not now"
            self.counters.bump("open_failures")
            self.reason = f"cannot open the CAN bus: {type(e).__name__}: {e}"
            log.debug("panel bus open failed", reason=self.reason)
            return False
        with self._lock:
            self._bus, self._broken = bus, None
            self.network.bus = bus
        self.counters.bump("opens")
        self._backoff = REOPEN_FIRST_S
        self.reason = "open"
        log.info("panel bus open", channel=getattr(bus, "channel_info", "?"))
        return True

    def _swap(self, reason: str) -> None:
        """Make before break: open a new bus, put it in place, then close the old one."""
        self._reopen = None
        try:
            bus = self.factory()
        except Exception as e:  # noqa: BLE001 - no new bus: keep the one we have
            self.counters.bump("open_failures")
            log.debug("panel bus reopen failed", reason=f"{type(e).__name__}: {e}")
            return
        with self._lock:
            old, self._bus = self._bus, bus
            self.network.bus = bus
        self.counters.bump("opens")
        log.info("panel bus reopened", reason=reason)
        if old is not None:
            try:
                old.shutdown()
            except Exception as e:  # noqa: BLE001 - a broken bus may fail to close; go on
                log.debug("panel bus shutdown failed", reason=str(e))

    def _drop(self, reason: str) -> None:
        """Close the bus; the reader opens it again after the back-off."""
        self._close_bus()
        self.reason = reason
        log.warning("panel bus dropped", reason=reason)
        self._stop.wait(self._backoff)
        self._backoff = min(REOPEN_MAX_S, self._backoff * 2)

    def _close_bus(self) -> None:
        with self._lock:
            bus, self._bus = self._bus, None
            self.network.bus = None
        if bus is not None:
            try:
                bus.shutdown()
            except Exception as e:  # noqa: BLE001 - a broken bus may fail to close; go on
                log.debug("panel bus shutdown failed", reason=str(e))
