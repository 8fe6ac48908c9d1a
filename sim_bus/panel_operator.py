"""What every simulated operator at a panel shares (the cellctl panel, sim_bus/panel_sim.py,
and the stock keypad, sim_bus/keypad_sim.py): the node's own python-can bus — opened when it
can be, dropped on a failed send or receive and opened again — the scenario's human
triggers, and the loop that steps an operator to absolute deadlines.

Contracts only (DESIGN §2): python-can, the `[panel]` keys of drivers/panel_contract.py and
the scenario; never the controller's driver.
"""

from __future__ import annotations

import socket
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any, Protocol

import can

from cellctl.core.scenario import ScenarioEvent
from drivers.panel_contract import DRIVER_KEYS

REOPEN_S = 0.5
WARN_EVERY_S = 5.0  # "bus not available" is a warning at most this often while retrying
MAX_FRAMES_A_STEP = 2000


def panel_bus_options(panel: Mapping[str, Any], **overrides: Any) -> dict[str, Any]:
    """can.Bus options from a `[panel]` table, overridden by command-line options."""
    opts = {k: v for k, v in panel.items() if k not in DRIVER_KEYS}
    opts.update({k: v for k, v in overrides.items() if v is not None})
    opts.setdefault("interface", "socketcand")
    opts.setdefault("channel", "can0")
    return opts


class UnknownInterface(ValueError):
    """No python-can interface of that name: retrying cannot help."""


def check_interface(opts: Mapping[str, Any]) -> None:
    """Refuse an interface python-can does not know (it would fail the same way forever)."""
    name = opts.get("interface")
    if name not in can.interfaces.VALID_INTERFACES:
        known = ", ".join(sorted(can.interfaces.VALID_INTERFACES))
        raise UnknownInterface(f"unknown python-can interface {name!r} (known: {known})")


def open_panel_bus(opts: Mapping[str, Any]) -> can.BusABC:
    """Open the bus; a socketcand hub is probed first (python-can would retry for 10 s)."""
    check_interface(opts)
    o = dict(opts)
    if o.get("interface") == "socketcand":
        o["port"] = int(o.get("port", 29536))
        o.setdefault("tcp_tune", True)  # no frame held back by Nagle's algorithm
        with socket.create_connection((o.get("host", "127.0.0.1"), o["port"]), timeout=0.2):
            pass
    return can.Bus(**o)


class Log(Protocol):
    def warning(self, event: str, **kw: Any) -> Any: ...
    def info(self, event: str, **kw: Any) -> Any: ...
    def debug(self, event: str, **kw: Any) -> Any: ...


class NodeBus:
    """The simulated node's own bus. `ensure(now)` opens it when due (and calls `on_open`),
    `send` never raises (a failure drops the bus), `drain(now)` hands each frame received
    to `on_frame`."""

    def __init__(self, factory: Callable[[], can.BusABC], log: Log, what: str,
                 on_open: Callable[[float], None], warn: bool = True) -> None:
        self.factory = factory
        self.log = log
        self.what = what  # "panel", "keypad": in the log lines
        self.on_open = on_open
        self.warn = warn  # a failed open: a (rate-limited) warning, else a debug line
        self.bus: can.BusABC | None = None
        self.reopens = 0
        self.now = 0.0  # the operator's clock at its last step
        self._next_open = 0.0
        self._failures = 0
        self._warned_at: float | None = None

    def ensure(self, now: float) -> bool:
        self.now = now
        if self.bus is not None:
            return True
        if now < self._next_open:
            return False
        try:
            self.bus = self.factory()
        except UnknownInterface:
            raise
        except Exception as e:  # noqa: BLE001 - python-can raises many kinds; retry later
            self._next_open = now + REOPEN_S
            self._failures += 1
            if not self.warn:
                self.log.debug(f"{self.what} bus not available", reason=str(e))
            elif self._warned_at is None or now - self._warned_at >= WARN_EVERY_S:
                self._warned_at = now
                self.log.warning(f"{self.what} bus not available, retrying", reason=str(e),
                                 attempts=self._failures, retry_every_s=REOPEN_S)
            return False
        if self._failures and self.warn:
            self.log.info(f"{self.what} bus open", after_attempts=self._failures + 1)
        self._failures, self._warned_at = 0, None
        self.on_open(now)
        return True

    def drop(self, reason: str) -> None:
        if self.bus is not None:
            try:
                self.bus.shutdown()
            except Exception:  # noqa: BLE001, S110 - a dead bus may not close cleanly
                pass
        self.bus = None
        self.reopens += 1
        self._next_open = self.now + REOPEN_S
        self.log.warning(f"{self.what} bus dropped", reason=reason)

    def send(self, arb: int, data: bytes) -> None:
        """The node's every frame (heartbeat, boot-up, SDO, EMCY, buttons or keys)."""
        if self.bus is None:
            return
        try:
            self.bus.send(can.Message(arbitration_id=arb, data=data, is_extended_id=False))
        except Exception as e:  # noqa: BLE001 - BrokenPipeError from socketcand, CanError
            self.drop(f"send failed: {type(e).__name__}: {e}")

    def drain(self, on_frame: Callable[[can.Message], None]) -> bool:
        """Every frame waiting, to `on_frame`; True when it stopped at the step's cap."""
        for _ in range(MAX_FRAMES_A_STEP):
            if self.bus is None:
                return False
            try:
                msg = self.bus.recv(timeout=0)
            except Exception as e:  # noqa: BLE001 - parse error or dead socket
                self.drop(f"receive failed: {e}")
                return False
            if msg is None:
                return False
            on_frame(msg)
        return True

    def close(self) -> None:
        if self.bus is not None:
            self.bus.shutdown()
            self.bus = None


@dataclass
class Trigger:
    """One of the scenario's human messages: armed (`due`) when its condition is met."""

    event: ScenarioEvent
    due: float | None = None
    fired: bool = False


def arm(triggers: Iterable[Trigger], kind: str, task: str, job: str | None, now: float,
        speed: float) -> None:
    """Arm the triggers waiting for `kind` ("on_start", "after_done") of `task` in `job`."""
    for t in triggers:
        e = t.event
        if (not t.fired and t.due is None and e.job == job and e.when.kind == kind
                and e.when.task == task):
            t.due = now + e.delay / speed


class Steppable(Protocol):
    def poll(self, now: float | None = None) -> None: ...
    def close(self) -> None: ...


def run_operator(op: Steppable, period_s: float = 0.01,
                 stop: Callable[[], bool] = lambda: False) -> None:
    """Step the operator to absolute deadlines until `stop()` says so."""
    deadline = time.monotonic()
    try:
        while not stop():
            op.poll()
            deadline += period_s
            delay = deadline - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            else:
                deadline = time.monotonic()
    finally:
        op.close()
