"""The panel driver's receive side (DESIGN §7.2), on its worker thread: each frame the link
read — a button frame, a keypad's key TPDO, an error frame (bus-off, error-passive), a
malformed frame, the panel's heartbeat and EMCY (through canopen's NMT master and EMCY
consumer) — becomes a press, an answer the driver gives itself, or a change of the panel's
health. A base of `PanelDriver` (drivers/panel.py), which holds the state it works on, so
every back-end runs it.
"""

from __future__ import annotations

from typing import Any

import can
from canopen.emcy import EmcyError

from drivers.panel_buserrors import classify
from drivers.panel_buttons import reply
from drivers.panel_codec import Button, Emcy, FrameError, Heartbeat, NodeState, Reply, ReplyResult
from drivers.panel_events import (
    PanelAnswered,
    PanelBusError,
    PanelEmergency,
    PanelOnline,
)
from drivers.panel_sdo import KeypadSetup

_WHY = {ReplyResult.UNKNOWN_TASK: "unknown task",
        ReplyResult.DUPLICATE: "duplicate (the same sequence number within 2 s)",
        ReplyResult.NOT_ALLOWED_NOW: "not allowed now (no task in hand for an implicit one)"}

NMT_RETRY_S = 0.5  # a panel not operational: NMT start again this often


class PanelFrames:
    """Frames in; the attributes are `PanelDriver`'s."""

    codec: Any
    _keypad: Any
    _link: Any
    _network: Any
    _desk: Any
    log: Any
    _counters: Any
    _desk_lock: Any
    _events: Any
    _setup: Any
    on_press: Any

    def _frame(self, msg: can.Message, now: float) -> None:
        if msg.is_error_frame:
            self._bus_error(msg, now)
            return
        if self._off_at_opens is not None:  # bus-off: what the old interface still held
            if self._counters["opens"] == self._off_at_opens:
                self._counters.bump("ignored")
                return
            self._off_at_opens = None
        if msg.is_remote_frame or msg.is_extended_id:
            self._counters.bump("ignored")
            return
        if self._keypad is not None and msg.arbitration_id == self._keypad.tpdo_id:
            self._keys(msg, now)
            return
        try:
            frame = self.codec.decode(msg.arbitration_id, msg.data)
        except FrameError as e:
            self._malformed(msg, e)
            return
        ours = isinstance(frame, Emcy) or (
            isinstance(frame, Heartbeat) and frame.node == self.codec.node)
        if ours:  # canopen's NMT master and EMCY consumer take it from here (callbacks below)
            self._network.notify(msg.arbitration_id, bytes(msg.data), now)
        elif isinstance(frame, Button) and self._keypad is None:
            self._button(frame, now)
        else:  # unknown ids, and frames only the controller sends (another controller?)
            self._counters.bump("ignored")

    def _bus_error(self, msg: can.Message, now: float) -> None:
        """An error frame: reported (at most once a second per kind), and on bus-off the
        interface restarted with back-off; the panel counts as lost until heard again, so
        the cell pauses at the next level boundary and says why."""
        self._counters.bump("error_frames")
        e = classify(msg.arbitration_id, bytes(msg.data))
        if e.bus_off:
            self._counters.bump("bus_offs")
            self._link.restart(f"{e.reason}: restarting the interface")
            self._off_at_opens = self._counters["opens"]
            if self._online or not self._lost_reported:
                self._lose(f"{e.reason}; the interface is restarted")
            self._last_hb_in = None
            self._started = now  # the heartbeat timeout counts from the restart
        last = self._bus_errors_at.get(e.state)
        if last is None or now - last >= 1.0 or e.bus_off:
            self._bus_errors_at[e.state] = now
            self._events.append(PanelBusError(e.state, e.reason))
            self.log.warning("CAN bus error", state=e.state, reason=e.reason)

    def _button(self, frame: Button, now: float) -> None:
        self._operational = True  # CiA 301: only an operational node sends PDOs
        with self._desk_lock:
            press, replies = self._desk.frame(frame, now)
        for r in replies:
            self._reply(r)
            self._answered(r, _WHY.get(r.result, "refused by the panel driver"))
        if press is not None:
            self._events.append(press)
            if self.on_press is not None:
                self.on_press()

    def _keys(self, msg: can.Message, now: float) -> None:
        """The keypad's key TPDO: its rising edges as button frames (profile keypad)."""
        assert self._keypad is not None
        try:
            buttons = self._keypad.frame(bytes(msg.data), now)
        except ValueError as e:  # shorter than its mapping: counted and ignored (CiA 301)
            self._counters.bump("malformed")
            self._counters.bump("bad_length")
            self.log.warning("malformed keypad frame", reason=str(e),
                             data=bytes(msg.data).hex())
            return
        for b in buttons:
            self._button(b, now)

    def _malformed(self, msg: can.Message, e: FrameError) -> None:
        self._counters.bump("malformed")
        self._counters.bump(e.kind)
        self.log.warning("malformed panel frame", frame=e.frame_name, reason=str(e),
                         data=bytes(msg.data).hex())
        if e.frame_name == "Button" and e.kind != "bad_length":  # a short PDO is ignored
            d = bytes(msg.data)
            r = reply(d[0], d[1] | d[2] << 8, d[3], ReplyResult.NOT_ALLOWED_NOW)
            self._reply(r)
            self._answered(r, f"malformed frame: {e}")

    def _answered(self, r: Reply, why: str) -> None:
        self._events.append(PanelAnswered(r.command, r.task, r.seq, r.result, why))

    def _heartbeat(self, state: int) -> None:
        """canopen's heartbeat callback (in the worker, which notified it)."""
        now = self.clock()
        self._counters.bump("heartbeats")
        self._last_hb_in = now
        before, self._panel_state = self._panel_state, state
        if not self._online:
            self._online, self._lost_reported = True, False
            self._events.append(PanelOnline(state))
            self.log.info("panel online", state=state)
        if state == NodeState.BOOT:
            self._counters.bump("boot_ups")
            if isinstance(self._setup, KeypadSetup):  # RAM lost: set it up again
                self._setup.configured = False
            self.log.info("panel booted", node=self.codec.node)
        if state == NodeState.OPERATIONAL:
            if not self._operational or before != NodeState.OPERATIONAL:
                self._operational = True
                self._resend()
            return
        self._operational = False
        if state == NodeState.STOPPED:  # §7.2 starts a booted or pre-operational node only: a
            if before != state:  # stop came from another NMT master (a service tool): kept
                self.log.warning("panel stopped by NMT: not started again", node=self.codec.node)
            return
        if state == NodeState.BOOT or before in (None, NodeState.BOOT):
            self._configure()
        if state == NodeState.BOOT or before != state or now - self._last_nmt >= NMT_RETRY_S:
            self._nmt_start(now)

    def _emcy(self, e: EmcyError) -> None:
        """canopen's EMCY callback: logged, counted, an event for the controller."""
        ev = PanelEmergency(e.code, e.register, bytes(e.data), e.get_desc())
        self._last_emergency = ev
        self._counters.bump("emergency_resets" if ev.reset else "emergencies")
        del self._remote.emcy.log[:-100]
        self._events.append(ev)
        log = self.log.info if ev.reset else self.log.warning
        log("panel emergency", code=f"{e.code:#06x}", register=e.register,
            description=ev.description, data=ev.data.hex())
