"""What the panel driver tells the controller (DESIGN §7.2): presses, the panel coming and
going, its emergencies — and the counters behind the report. Plain values, so the scan can
keep them in its input image.
"""

from __future__ import annotations

import threading
from collections.abc import Iterable
from dataclasses import dataclass, field

from drivers.panel_codec import ButtonCommand
from drivers.panel_contract import MESSAGE_OF

COUNTER_NAMES = (
    "frames", "ignored", "malformed", "bad_length", "unknown_command", "bad_value",
    "unknown_task", "task0_not_allowed", "duplicates", "presses", "replies", "unanswered",
    "heartbeats", "panel_lost", "internal_errors", "opens", "open_failures", "sent",
    "send_errors", "send_skipped", "receive_errors", "reopens", "spins", "tx_full",
    "tx_full_reports", "nmt_starts", "boot_ups", "emergencies", "emergency_resets",
    "sdo_writes", "sdo_failures", "pdo_held", "late_answers", "error_frames", "bus_offs",
    "restarts",
)


class Counters:
    """Named counters bumped from the driver's threads; read as a snapshot dict."""

    def __init__(self, names: Iterable[str] = COUNTER_NAMES) -> None:
        self._lock = threading.Lock()
        self._c: dict[str, int] = dict.fromkeys(names, 0)

    def bump(self, name: str, by: int = 1) -> None:
        with self._lock:
            self._c[name] = self._c.get(name, 0) + by

    def snapshot(self) -> dict[str, int]:
        with self._lock:
            return dict(self._c)

    def __getitem__(self, name: str) -> int:
        with self._lock:
            return self._c.get(name, 0)


@dataclass(frozen=True)
class ButtonPress:
    """A valid button press: the message for the controller, with the task resolved."""

    command: ButtonCommand
    task: int  # the task number (an implicit 0 already resolved)
    seq: int
    key: int
    implicit: bool  # the frame said task 0
    received: float  # driver clock

    @property
    def message(self) -> str:
        return MESSAGE_OF[self.command]


@dataclass(frozen=True)
class PanelOnline:
    state: int  # the NMT state the panel's heartbeat carried


@dataclass(frozen=True)
class PanelLost:
    reason: str


@dataclass(frozen=True)
class PanelEmergency:
    """An EMCY from the panel (0x080+P): code 0 is an error reset (the panel is fine again)."""

    code: int
    register: int
    data: bytes
    description: str = ""

    @property
    def reset(self) -> bool:
        return self.code & 0xFF00 == 0


@dataclass(frozen=True)
class PanelConfigured:
    """The keypad's SDO set-up ran: each step with whether it was checked good."""

    steps: tuple[dict[str, object], ...]


@dataclass(frozen=True)
class PanelBusError:
    """An error frame on the panel's bus (bus-off, error-passive, …), for the journal."""

    state: str
    reason: str


PanelEvent = (ButtonPress | PanelOnline | PanelLost | PanelEmergency | PanelConfigured
              | PanelBusError)


@dataclass
class PanelStatus:
    online: bool = False
    state: int | None = None  # the panel's NMT state from its last heartbeat
    last_heartbeat: float | None = None
    counters: dict[str, int] = field(default_factory=dict)
    reason: str = ""  # why the panel is not ready ("" when it is operational)
    emergencies: tuple[int, ...] = ()  # EMCY codes active (since the last error reset)
    last_emergency: PanelEmergency | None = None
    heartbeat_gap_max_ms: float = 0.0  # the controller heartbeat's longest gap, on the wire


@dataclass(frozen=True)
class PanelAnswered:
    """A button frame the driver answered itself (unknown task, duplicate, malformed, not
    answered in time): the controller journals it like any other message and its answer."""

    command: int
    task: int  # as on the wire
    seq: int
    result: int
    why: str
