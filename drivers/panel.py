"""The push-button panel driver's face (DESIGN §7.2, §8, §11): the controller as CANopen NMT
master and node C of its own, the panel a CiA 301 node P.

Like python-can's `BusABC`, `PanelDriver` declares everything callers use — `start`, `poll`,
`show`, `leds`, `set_context`, `answer`, `status`, `counters`, `online`, `panel_state`,
`node`, `close` — and holds the driver's logic once: button decoding and duplicates
(panel_buttons.py), the receive side (panel_frames.py), NMT, heartbeat supervision, replies,
display and LEDs. Back-ends fill in a few internals: `_make_link` (the transport, with the
face of `panel_link.Link`), `_start_io`, `_stop_io`, `_submit` (how a controller-side item
reaches the logic), `_pump` (what `poll` does first) and `_heartbeat_gap_max_s`. Back-ends:
CAN over python-can, on threads (`panel_can.CanPanel`), and in-process on an injected clock
(`panel_local.LocalPanel`, for `cellctl sim`). The profile (cellctl or a stock keypad,
panel_keypad.py) is the same for both. The controller-facing methods never block; no frame,
however bad, reaches the caller as an exception.
"""

from __future__ import annotations

import threading
import time
from abc import ABC, abstractmethod
from collections import deque
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any

import canopen

from cellctl.logs import get_logger
from drivers.panel_buttons import ButtonDesk
from drivers.panel_codec import (
    HEARTBEAT_PERIOD_S,
    CellState,
    Display,
    Heartbeat,
    Leds,
    NmtCommand,
    NodeState,
    PanelCodec,
    Reply,
    ReplyResult,
    display_byte,
)
from drivers.panel_events import (
    COUNTER_NAMES,
    ButtonPress,
    Counters,
    PanelConfigured,
    PanelEmergency,
    PanelEvent,
    PanelLost,
    PanelOnline,
    PanelStatus,
)
from drivers.panel_frames import NMT_RETRY_S, PanelFrames
from drivers.panel_keypad import Keypad, KeypadConfig, load_od
from drivers.panel_link import Link
from drivers.panel_sdo import KeypadSetup, PanelSetup

__all__ = ["COUNTER_NAMES", "ButtonPress", "PanelDriver", "PanelEmergency", "PanelEvent",
           "PanelLost", "PanelOnline", "PanelStatus"]

DISPLAY_REFRESH_S = 1.0  # the display is re-sent this often while the panel is operational
NMT_SILENT_RETRY_S = 1.0  # a panel not heard: NMT start and the SDO set-up this often
REOPEN_WHILE_LOST_S = 1.0  # silent on a socketcand hub: reopen after 1 s, 2 s, 4 s, 8 s …
REOPEN_WHILE_LOST_MAX_S = 8.0
MAX_EVENTS = 10000
Item = tuple[Any, ...]  # ("frame", msg) | ("show", Display) | ("leds", Leds) | ("send", Reply)
# | ("context", human, robot, following)


class PanelDriver(PanelFrames, ABC):
    """One panel node on one CAN link (frames in: drivers/panel_frames.py)."""

    def __init__(self, task_numbers: Iterable[int], node: int = 0x15, controller: int = 0x01,
                 heartbeat_timeout_s: float = 1.0, clock: Callable[[], float] = time.monotonic,
                 *, reopen_when_silent: bool = False, sdo_setup: bool = True,
                 heartbeat_period_s: float = HEARTBEAT_PERIOD_S,
                 panel_heartbeat_ms: int = round(HEARTBEAT_PERIOD_S * 1000),
                 keypad: KeypadConfig | None = None) -> None:
        self.codec = PanelCodec(node, controller)
        self.heartbeat_timeout_s = heartbeat_timeout_s
        self.heartbeat_period_s = heartbeat_period_s
        self.panel_heartbeat_ms = panel_heartbeat_ms
        self.reopen_when_silent = reopen_when_silent
        self.sdo_setup = sdo_setup
        self.clock = clock
        self.log = get_logger("cellctl.drivers.panel", agent="human")
        self._counters = Counters(COUNTER_NAMES)
        self._desk = ButtonDesk(frozenset(task_numbers), self._counters)
        self._desk_lock = threading.Lock()  # the logic and `answer` share the desk
        self._link: Link = self._make_link()
        self._network = self._link.network
        od = load_od(keypad.eds, node) if keypad is not None else canopen.ObjectDictionary()
        self._remote = canopen.RemoteNode(node, od)
        self._network.add_node(self._remote)
        # profile keypad: its PDO maps from the EDS (DESIGN §7.2 "Profiles")
        self._keypad = Keypad(self._remote, keypad, self._link.send) if keypad else None
        self._remote.nmt.add_heartbeat_callback(self._heartbeat)
        self._remote.emcy.add_callback(self._emcy)
        self._events: deque[PanelEvent] = deque(maxlen=MAX_EVENTS)
        # called on the driver's thread once a press is queued for `poll` (the controller
        # wakes its scan with it: a press is scanned when it arrives, DESIGN §9)
        self.on_press: Callable[[], None] | None = None
        # the controller's own heartbeat (0x700+C, operational), sent by the back-end's timer
        self._heartbeat_out = self.codec.encode(Heartbeat(controller, NodeState.OPERATIONAL))
        # the logic's state (only the logic writes it)
        self._online = False
        self._panel_state: int | None = None
        self._operational = False  # PDOs may go out: the panel is (or was just told to be) so
        self._display = Display(task=0)
        self._leds = Leds()
        self._display_sent: float | None = None
        self._leds_dirty = True
        self._started = clock()
        self._last_hb_in: float | None = None
        self._last_nmt = -1e9
        self._lost_reported = False
        self._next_reopen = 0.0
        self._reopen_every = REOPEN_WHILE_LOST_S
        self._last_emergency: PanelEmergency | None = None
        self._bus_errors_at: dict[str, float] = {}
        self._off_at_opens: int | None = None  # bus-off: frames wait for the restart
        consumer_ms = max(1, round(heartbeat_timeout_s * 1000))
        self._setup: PanelSetup = (
            PanelSetup(self._remote, self._link, self._counters, controller, panel_heartbeat_ms,
                       consumer_ms) if self._keypad is None else
            KeypadSetup(self._remote, self._link, self._counters, controller,
                        panel_heartbeat_ms, consumer_ms, self._keypad.pdo_maps,
                        lambda steps: self._events.append(PanelConfigured(tuple(steps)))))

    def __new__(cls, *args: Any, **kwargs: Any) -> PanelDriver:
        """`PanelDriver(factory, task_numbers, …)` builds the CAN back-end, as `can.Bus(…)`
        builds an interface's bus; a back-end class builds itself."""
        if cls is PanelDriver:
            from drivers.panel_can import CanPanel  # the face imports no back-end at load

            return super().__new__(CanPanel)
        return super().__new__(cls)

    @classmethod
    def from_cell(cls, cell: Any, clock: Callable[[], float] = time.monotonic,
                  **overrides: Any) -> PanelDriver:
        """The driver a cell's `[panel]` names: today the CAN back-end."""
        from drivers.panel_can import CanPanel

        return CanPanel.from_cell(cell, clock, **overrides)

    # --- back-end internals -----------------------------------------------------------------
    @abstractmethod
    def _make_link(self) -> Link:
        """The transport (called once, from `__init__`, after the counters exist)."""

    @abstractmethod
    def _start_io(self) -> None:
        """Start whatever moves frames and time (threads, or nothing in-process)."""

    @abstractmethod
    def _stop_io(self) -> None:
        """Stop it and close the link."""

    @abstractmethod
    def _submit(self, item: Item) -> None:
        """Hand one controller-side item to the logic (`_handle`), in order."""

    @abstractmethod
    def _pump(self, now: float) -> None:
        """What `poll` does before it drains the events (start the I/O; step in-process)."""

    @property
    @abstractmethod
    def _heartbeat_gap_max_s(self) -> float:
        """The controller heartbeat's longest gap on the wire."""

    # --- the controller's side: never blocks -----------------------------------------------
    def start(self) -> None:
        """Start the I/O (idempotent)."""
        self._start_io()

    def poll(self, now: float | None = None) -> list[PanelEvent]:
        """The driver's events since the last poll: presses, the panel coming and going."""
        self._pump(self.clock() if now is None else now)
        out = []
        while self._events:
            out.append(self._events.popleft())
        n = sum(isinstance(e, ButtonPress) for e in out)
        if n:
            self._counters.bump("presses", n)  # presses the controller has in hand
        return out

    def set_context(self, human_task: int | None, robot_task: int | None,
                    human_next: Iterable[int] = ()) -> None:
        """The agents' current tasks, for buttons that say task 0 (implicit), and the human's
        remaining tasks (a keypad's DELEGATE may choose among them)."""
        self._submit(("context", human_task or None, robot_task or None, tuple(human_next)))

    def show(self, task: int | None, level: int = 0, cell_state: int = CellState.RUNNING,
             job: int = 0, robot_task: int | None = None) -> None:
        """What the display shows; sent when it changes and refreshed every second."""
        self._submit(("show", Display(task=task or 0, level=display_byte(level),
                                      cell_state=int(cell_state), job=display_byte(job),
                                      robot_task=robot_task or 0)))

    def leds(self, red: int = 0, green: int = 0, blue: int = 0, blink: int = 0) -> None:
        self._submit(("leds", Leds(red, green, blue, blink)))

    def answer(self, press: ButtonPress, result: ReplyResult) -> None:
        """The controller's answer to a press (sent at once)."""
        with self._desk_lock:
            r = self._desk.answer(press, result)
        if r is not None:
            self._counters.bump("replies")  # decided here: the counters agree at once
            self._submit(("send", r))

    @property
    def counters(self) -> dict[str, int]:
        return self._counters.snapshot()

    @property
    def online(self) -> bool:
        """The panel's heartbeat is heard."""
        return self._online

    @property
    def panel_state(self) -> int | None:
        """The panel's NMT state from its last heartbeat (None: not heard)."""
        return self._panel_state

    @property
    def node(self) -> int:
        """The panel's node id (P)."""
        return self.codec.node

    @property
    def status(self) -> PanelStatus:
        active = tuple(e.code for e in list(self._remote.emcy.active))
        return PanelStatus(self._online, self._panel_state, self._last_hb_in,
                           self._counters.snapshot(), self._reason(), active,
                           self._last_emergency, round(self._heartbeat_gap_max_s * 1000.0, 1))

    def close(self) -> None:
        """Stop the I/O, then close the link."""
        self._stop_io()

    # --- the logic ---------------------------------------------------------------------------
    def _handle(self, item: Item) -> None:
        kind, now = item[0], self.clock()
        if kind == "frame":
            self._frame(item[1], now)
        elif kind == "show":
            d: Display = item[1]
            with self._desk_lock:
                self._desk.human_task = d.task or None
                self._desk.robot_task = d.robot_task or self._desk.robot_task
            if d != self._display:
                self._display, self._display_sent = d, None
        elif kind == "leds":
            if item[1] != self._leds:
                self._leds, self._leds_dirty = item[1], True
        elif kind == "send":
            self._send(item[1])
        elif kind == "context":
            with self._desk_lock:
                self._desk.human_task, self._desk.robot_task = item[1], item[2]
            if self._keypad is not None:
                self._keypad.context(item[1], item[2], item[3] if len(item) > 3 else ())

    def _tick(self, now: float) -> None:
        with self._desk_lock:
            expired = self._desk.expire(now)
        for r in expired:  # result 5, try again: no answer yet, so no message answered
            self._reply(r)
        self._supervise(now)
        if (self._panel_state is not None and self._panel_state not in (
                NodeState.OPERATIONAL, NodeState.STOPPED)
                and self._online and now - self._last_nmt >= NMT_RETRY_S):
            self._nmt_start(now)
        elif not self._online and self._link.up and now - self._last_nmt >= NMT_SILENT_RETRY_S:
            # a node that booted before us and keeps quiet (pre-operational, 0x1017 = 0 as
            # from the factory) never says boot-up again: ask for its heartbeat and start it;
            # no PDO goes to it before it is heard
            self._last_nmt = now
            self._configure()
            self._counters.bump("nmt_starts")
            self._remote.nmt.send_command(NmtCommand.START)
        if not self._operational or not self._link.up:
            return
        if self._display_sent is None or now - self._display_sent >= DISPLAY_REFRESH_S:
            if self._send(self._display):
                self._display_sent = now
        if self._leds_dirty and self._send(self._leds):
            self._leds_dirty = False
        if self._keypad is not None:
            self._keypad.flush(now)  # what the keys may do now, the flashes ending

    def _supervise(self, now: float) -> None:
        since = self._last_hb_in if self._last_hb_in is not None else self._started
        silent = now - since
        if silent < self.heartbeat_timeout_s:
            return
        if self._online or not self._lost_reported:
            reason = f"no heartbeat from panel node {self.codec.node:#04x} for {silent:.1f} s"
            if not self._link.up or self._link.tx_full:
                reason += f" ({self._link.reason})"
            self._lose(reason)
            self.log.warning("panel lost", reason=reason)
            self._reopen_every = REOPEN_WHILE_LOST_S
            self._next_reopen = now + self._reopen_every
        elif self.reopen_when_silent and self._link.up and now >= self._next_reopen:
            # Lost for a while with the bus "up": the hub may be gone under us (socketcand
            # gives no error on a closed socket). Reopen; harmless if it was only the panel.
            self._link.reopen("panel silent: reopening the bus")
            self._reopen_every = min(REOPEN_WHILE_LOST_MAX_S, 2 * self._reopen_every)
            self._next_reopen = now + self._reopen_every

    def _lose(self, reason: str) -> None:
        """The panel counts as lost (no heartbeat, bus-off) until it is heard again."""
        self._online, self._operational, self._lost_reported = False, False, True
        self._panel_state = None
        self._counters.bump("panel_lost")
        if isinstance(self._setup, KeypadSetup):
            self._setup.configured = False
        self._events.append(PanelLost(reason))

    def _reason(self) -> str:
        if not self._link.up or self._link.tx_full:
            return self._link.reason
        if not self._online:
            return f"no heartbeat from panel node {self.codec.node:#04x}"
        if self._panel_state != NodeState.OPERATIONAL:
            name = NodeState(self._panel_state).name if self._panel_state in tuple(NodeState) \
                else str(self._panel_state)
            return f"panel node {self.codec.node:#04x} is {name}, not operational"
        return ""

    def _nmt_start(self, now: float) -> None:
        """NMT start for the panel, then display and LEDs again (the node takes them once
        operational, and frames keep their order on the bus)."""
        self._last_nmt = now
        self._counters.bump("nmt_starts")
        self._remote.nmt.send_command(NmtCommand.START)
        self._operational = True
        self._resend()

    def _resend(self) -> None:
        self._display_sent, self._leds_dirty = None, True
        now = self.clock()
        if self._link.up and self._send(self._display):
            self._display_sent = now
        if self._link.up and self._send(self._leds):
            self._leds_dirty = False

    def _configure(self) -> None:
        if self.sdo_setup and not self._setup.configured:
            self._setup.start()

    def _reply(self, r: Reply) -> None:
        self._counters.bump("replies")
        self._send(r)

    def _send(self, frame: Display | Leds | Reply) -> bool:
        if not self._operational:
            self._counters.bump("pdo_held")
            return False
        if self._keypad is not None:  # no display, no reply frame: the LEDs say it
            now = self.clock()
            if isinstance(frame, Reply):
                self._keypad.reply(frame, now)
            elif isinstance(frame, Display):
                self._keypad.display = frame
            return self._keypad.flush(now, force=not isinstance(frame, Leds))
        arb, data = self.codec.encode(frame)
        return self._link.send(arb, data)


def driver_options(cell: Any) -> dict[str, Any]:
    """The driver's keyword arguments from a cell's raw `[panel]` table (every back-end's)."""
    panel: Mapping[str, Any] = cell.panel or {}
    if not isinstance(panel.get("sdo_setup", True), bool):
        raise ValueError(f"panel.sdo_setup: must be true or false, got {panel['sdo_setup']!r}")
    kw: dict[str, Any] = {
        "node": int(panel.get("node_id", 0x15)),
        "controller": int(panel.get("controller_node", 0x01)),
        "heartbeat_timeout_s": float(panel.get("heartbeat_timeout_ms", 1000)) / 1000.0,
        "sdo_setup": panel.get("sdo_setup", True),
    }
    if panel.get("profile", "cellctl") == "keypad":
        base = Path(cell.path).parent if getattr(cell, "path", None) else None
        kw["keypad"] = KeypadConfig.from_panel(panel, base)
    return kw
