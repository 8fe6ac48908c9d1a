"""The panel driver against an independent CiA 301 node, written here with `canopen` (not the
project's simulated panel), over the simulated CAN bus with python-can's socketcand client.

The node is what a stock CANopen I/O panel does: boot-up, pre-operational until NMT start,
heartbeat at its 0x1017 period, an SDO server, RPDOs taken and TPDOs sent only while
operational; its PDO bytes are read and written here by hand from DESIGN §7.2's table. The
driver must take it to operational, show the display on 0x300+P, answer presses on 0x400+P,
set it up over SDO (or drive it without), and recover a reboot — display and LEDs re-sent.
"""

from __future__ import annotations

import dataclasses
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import canopen
import pytest
from canopen.objectdictionary import ODRecord, ODVariable, datatypes

from cellctl.core.cellfile import load_cell
from drivers.panel import ButtonPress, PanelDriver, PanelEvent
from drivers.panel_codec import ReplyResult

CELL = Path(__file__).resolve().parent / "data" / "fast_cell.toml"
P = 0x15


def _var(name: str, index: int, sub: int, dtype: int, default: int) -> ODVariable:
    v = ODVariable(name, index, sub)
    v.data_type, v.default, v.access_type = dtype, default, "rw"
    return v


class StockPanel:
    """A CiA 301 panel node on canopen's LocalNode, its PDOs by hand."""

    def __init__(self, port: int, sdo: bool = True, producer_ms: int = 100) -> None:
        od = canopen.ObjectDictionary()
        od.add_object(_var("Producer heartbeat time", 0x1017, 0, datatypes.UNSIGNED16,
                           producer_ms))
        consumer = ODRecord("Consumer heartbeat time", 0x1016)
        consumer.add_member(_var("Number of entries", 0x1016, 0, datatypes.UNSIGNED8, 1))
        consumer.add_member(_var("Consumer 1", 0x1016, 1, datatypes.UNSIGNED32, 0))
        od.add_object(consumer)
        self.node = canopen.LocalNode(P, od)
        self.net = canopen.Network()
        self.net.connect(interface="socketcand", channel="can0", host="127.0.0.1", port=port)
        self.net.add_node(self.node)
        if not sdo:  # a panel with no SDO server at all
            self.net.unsubscribe(0x600 + P)
        self.lock = threading.Lock()
        self.displays: list[tuple[int, int, int, int, int]] = []
        self.leds: list[bytes] = []
        self.replies: list[tuple[int, int, int, int]] = []
        self.ignored = 0
        self.net.subscribe(0x300 + P, self._display)
        self.net.subscribe(0x200 + P, self._leds)
        self.net.subscribe(0x400 + P, self._reply)
        self.seq = 0

    @property
    def operational(self) -> bool:
        return self.node.nmt.state == "OPERATIONAL"

    def boot(self) -> None:
        """Power-on: boot-up message (state 0), then pre-operational with heartbeats."""
        with self.lock:
            self.displays.clear()
            self.leds.clear()
        self.node.nmt.state = "INITIALISING"
        self.node.nmt.state = "PRE-OPERATIONAL"

    def _taken(self, data: bytes, length: int) -> bool:
        ok = self.operational and len(data) >= length
        if not ok:
            self.ignored += 1
        return ok

    def _display(self, can_id: int, data: bytearray, ts: float) -> None:
        d = bytes(data)
        if self._taken(d, 7):  # b0-1 task, b2 level, b3 cell state, b4 job, b5-6 robot task
            with self.lock:
                self.displays.append((d[0] | d[1] << 8, d[2], d[3], d[4], d[5] | d[6] << 8))

    def _leds(self, can_id: int, data: bytearray, ts: float) -> None:
        if self._taken(bytes(data), 7):
            with self.lock:
                self.leds.append(bytes(data[:7]))

    def _reply(self, can_id: int, data: bytearray, ts: float) -> None:
        d = bytes(data)
        if self._taken(d, 5):  # b0 command, b1-2 task, b3 seq, b4 result
            with self.lock:
                self.replies.append((d[0], d[1] | d[2] << 8, d[3], d[4]))

    def press(self, command: int, task: int) -> int:
        assert self.operational
        seq, self.seq = self.seq, (self.seq + 1) & 0xFF
        self.net.send_message(0x180 + P, bytes([command, task & 0xFF, task >> 8, seq, command]))
        return seq

    def close(self) -> None:
        self.net.disconnect()


def driver_for(port: int, **overrides: Any) -> PanelDriver:
    cell = load_cell(CELL)
    panel = dict(cell.panel or {}, interface="socketcand", channel="can0", host="127.0.0.1",
                 port=port)
    return PanelDriver.from_cell(dataclasses.replace(cell, panel=panel), **overrides)


def pump(d: PanelDriver, events: list[PanelEvent], cond: Callable[[], bool],
         timeout: float = 30.0) -> bool:
    """Poll the driver as a scan would, every 10 ms, until the condition holds."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        events.extend(d.poll())
        if cond():
            return True
        time.sleep(0.01)
    return cond()


@pytest.mark.parametrize("sdo", [True, False], ids=["with-sdo", "no-sdo"])
def test_driver_takes_a_stock_node_to_operational_and_through_a_reboot(
        hub: Any, sdo: bool) -> None:
    port = hub.info["port"]
    panel = StockPanel(port, sdo=sdo)
    d = driver_for(port)
    events: list[PanelEvent] = []
    try:
        d.show(40, level=2, job=1, robot_task=3)
        d.leds(green=0x0102)
        assert pump(d, events, lambda: d.counters["opens"] == 1)
        time.sleep(0.1)  # the hub lets a client join a moment after its `< ok >`
        panel.boot()
        assert pump(d, events, lambda: panel.operational and bool(panel.displays))
        assert panel.displays[-1] == (40, 2, 1, 1, 3)
        assert pump(d, events, lambda: bool(panel.leds))
        assert panel.leds[-1] == bytes([0, 0, 2, 1, 0, 0, 0])
        assert pump(d, events, lambda: d.online and d.status.state == 0x05)
        # optional SDO set-up: its own heartbeat 200 ms, ours supervised for 600 ms
        if sdo:
            assert pump(d, events, lambda: d.counters["sdo_writes"] >= 2)
            assert panel.node.sdo[0x1017].raw == 200
            assert panel.node.sdo[0x1016][1].raw == (0x01 << 16) | 600
        else:
            assert pump(d, events, lambda: d.counters["sdo_failures"] == 1)
        # a press, answered on 0x400+P with command, task and sequence echoed
        seq = panel.press(1, 40)
        assert pump(d, events, lambda: any(isinstance(e, ButtonPress) for e in events))
        press = next(e for e in events if isinstance(e, ButtonPress))
        assert (press.message, press.task, press.seq) == ("done", 40, seq)
        d.answer(press, ReplyResult.ACCEPTED)
        assert pump(d, events, lambda: bool(panel.replies))
        assert panel.replies == [(1, 40, seq, 0)]
        # a reboot well within the heartbeat timeout: started again, display and LEDs re-sent
        d.show(3, level=2, job=1, robot_task=0)
        assert pump(d, events, lambda: bool(panel.displays) and panel.displays[-1][0] == 3)
        lost_before, boots_before = d.counters["panel_lost"], d.counters["boot_ups"]
        panel.boot()  # clears what the panel shows; the driver may start it again at once
        assert pump(d, events, lambda: d.counters["boot_ups"] > boots_before
                    and panel.operational and bool(panel.displays) and bool(panel.leds))
        assert panel.displays[-1] == (3, 2, 1, 1, 0)
        assert panel.leds[-1] == bytes([0, 0, 2, 1, 0, 0, 0])
        assert d.counters["panel_lost"] == lost_before and d.counters["boot_ups"] >= 2
        assert d.counters["internal_errors"] == 0 and d.counters["malformed"] == 0
    finally:
        d.close()
        panel.close()


def test_a_quiet_node_that_booted_before_the_controller_is_started(hub: Any) -> None:
    """A stock node powered before the controller: its boot-up went unheard, it waits
    pre-operational and, with 0x1017 = 0 as from the factory, sends no heartbeat. The driver
    sets its heartbeat over SDO and starts it (DESIGN §7.2: the controller is the NMT master)."""
    port = hub.info["port"]
    panel = StockPanel(port, producer_ms=0)
    time.sleep(0.1)
    panel.boot()  # nobody listening yet
    time.sleep(0.3)
    d = driver_for(port)
    events: list[PanelEvent] = []
    try:
        d.show(7, level=1, job=1)
        assert pump(d, events, lambda: panel.operational and d.online, timeout=30)
        assert panel.node.sdo[0x1017].raw == 200
        assert pump(d, events, lambda: bool(panel.displays) and panel.displays[-1][0] == 7)
    finally:
        d.close()
        panel.close()


def test_a_panel_stopped_by_another_nmt_master_is_not_started_again(hub: Any) -> None:
    """§7.2: the controller starts a booted or pre-operational node; a stop (0x04) that a
    service tool sent is the panel's state to keep, not one to undo every 0.5 s."""
    port = hub.info["port"]
    panel = StockPanel(port)
    d = driver_for(port)
    events: list[PanelEvent] = []
    try:
        assert pump(d, events, lambda: d.counters["opens"] == 1)
        time.sleep(0.1)  # the hub lets a client join a moment after its `< ok >`
        panel.boot()
        assert pump(d, events, lambda: panel.operational and d.status.state == 0x05)
        panel.node.nmt.state = "STOPPED"
        assert pump(d, events, lambda: d.status.state == 0x04)
        starts = d.counters["nmt_starts"]
        pump(d, events, lambda: False, timeout=1.6)  # over three NMT retry periods
        assert panel.node.nmt.state == "STOPPED"
        assert d.counters["nmt_starts"] == starts
    finally:
        d.close()
        panel.close()
