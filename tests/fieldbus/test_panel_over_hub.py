"""The panel driver against the simulated operator, each in its own process over the
simulated CAN bus (socketcand hub): a task done end to end, the panel lost and regained, and
the hub itself restarted under both of them.
"""

from __future__ import annotations

import re
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import can

from cellctl.core.cellfile import load_cell
from drivers.panel import ButtonPress, PanelDriver, PanelEvent, PanelLost, PanelOnline
from drivers.panel_can import CanPanel
from drivers.panel_codec import CellState, NodeState, PanelCodec, Reply, ReplyResult
from drivers.panel_link import open_bus

DATA = Path(__file__).resolve().parent / "data"
CELL = DATA / "fast_cell.toml"
# the driver's heartbeat supervision (short, to see a loss soon; beats come every 200 ms)
HEARTBEAT_TIMEOUT_S = 1.0


def driver_for(port: int) -> PanelDriver:
    cell = load_cell(CELL)
    opts = {"interface": "socketcand", "channel": "can0", "host": "127.0.0.1", "port": port}
    return CanPanel(lambda: open_bus(opts), [t.number for t in cell.tasks.values()],
                       node=0x15, heartbeat_timeout_s=HEARTBEAT_TIMEOUT_S)


def pump(d: PanelDriver, until: Callable[[list[PanelEvent]], bool], events: list[PanelEvent],
         timeout: float = 30.0) -> bool:
    """Poll the driver every 10 ms (the scan), collecting events, until the condition holds."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        events.extend(d.poll())
        if until(events):
            return True
        time.sleep(0.01)
    return False


def presses(events: list[PanelEvent]) -> list[ButtonPress]:
    return [e for e in events if isinstance(e, ButtonPress)]


def panel(spawn: Any, port: int) -> Any:
    return spawn(["sim-panel", "--cell", str(CELL), "--speed", "2", "--interface", "socketcand",
                  "--host", "127.0.0.1", "--port", str(port), "--channel", "can0"])


def test_task_done_end_to_end_with_reply(hub: Any, spawn: Any) -> None:
    port = hub.info["port"]
    sniffer = can.Bus(interface="socketcand", channel="can0", host="127.0.0.1", port=port)
    d = driver_for(port)
    events: list[PanelEvent] = []
    try:
        panel(spawn, port)
        assert pump(d, lambda ev: d.panel_state == NodeState.OPERATIONAL, events)
        assert any(isinstance(e, PanelOnline) for e in events)
        d.show(40, level=1, cell_state=CellState.RUNNING, job=1)  # T4, number 40: 0.4 s / 2
        t0 = time.monotonic()
        assert pump(d, lambda ev: bool(presses(ev)), events)
        press = presses(events)[0]
        assert press.message == "done" and press.task == 40 and time.monotonic() - t0 > 0.15
        d.answer(press, ReplyResult.ACCEPTED)
        d.show(None, level=1, cell_state=CellState.RUNNING, job=1)
        codec = PanelCodec()
        deadline = time.monotonic() + 30  # a hang guard
        reply = None
        while reply is None and time.monotonic() < deadline:
            m = sniffer.recv(0.1)
            if m is not None and m.arbitration_id == codec.frame_id("Reply"):
                reply = codec.decode(m.arbitration_id, m.data)
        assert reply == Reply(1, 40, press.seq, ReplyResult.ACCEPTED)
        pump(d, lambda ev: False, events, timeout=0.5)
        assert len(presses(events)) == 1  # answered and taken off the display: no repeat
        assert d.counters["malformed"] == 0 and d.counters["internal_errors"] == 0
    finally:
        d.close()
        sniffer.shutdown()


def test_panel_heartbeat_lost_and_regained(hub: Any, spawn: Any) -> None:
    port = hub.info["port"]
    d = driver_for(port)
    events: list[PanelEvent] = []
    try:
        first = panel(spawn, port)
        assert pump(d, lambda ev: d.panel_state == NodeState.OPERATIONAL, events)
        events.clear()  # a panel not yet heard at start-up is reported lost too
        first.kill()
        assert pump(d, lambda ev: any(isinstance(e, PanelLost) for e in ev), events)
        assert not d.online
        lost = next(e for e in events if isinstance(e, PanelLost))
        # lost only once a whole timeout passed without a beat (how much longer: the load)
        m = re.fullmatch(r"no heartbeat from panel node 0x15 for (\d+\.\d) s.*", lost.reason)
        assert m is not None, lost.reason
        assert float(m.group(1)) >= HEARTBEAT_TIMEOUT_S
        events.clear()
        panel(spawn, port)
        assert pump(d, lambda ev: any(isinstance(e, PanelOnline) for e in ev), events)
        assert pump(d, lambda ev: d.panel_state == NodeState.OPERATIONAL, events)  # NMT again
        d.show(3, level=1, cell_state=CellState.RUNNING, job=1)
        assert pump(d, lambda ev: bool(presses(ev)), events)
        assert presses(events)[0].task == 3
    finally:
        d.close()


def test_hub_restarted_under_driver_and_panel(spawn: Any) -> None:
    hub = spawn(["sim-bus", "--port", "0"])
    hub_port = hub.info["port"]  # the restarted hub takes the port the first one was given
    d = driver_for(hub_port)
    events: list[PanelEvent] = []
    try:
        panel(spawn, hub_port)
        assert pump(d, lambda ev: d.panel_state == NodeState.OPERATIONAL, events)
        hub.kill()  # the hub vanishes: python-can's socketcand client sees no error on recv
        assert pump(d, lambda ev: any(isinstance(e, PanelLost) for e in ev), events)
        events.clear()
        time.sleep(0.3)
        spawn(["sim-bus", "--port", str(hub_port)])
        assert pump(d, lambda ev: any(isinstance(e, PanelOnline) for e in ev), events)
        assert d.counters["opens"] >= 2
        d.show(1, level=1, cell_state=CellState.RUNNING, job=1)
        assert pump(d, lambda ev: bool(presses(ev)), events)
        assert presses(events)[0].task == 1
    finally:
        d.close()


def test_panel_rebooting_within_the_heartbeat_timeout_is_driven_again(hub: Any,
                                                                      spawn: Any) -> None:
    port = hub.info["port"]
    d = driver_for(port)
    events: list[PanelEvent] = []
    try:
        spawn(["sim-panel", "--cell", str(CELL), "--speed", "0.25", "--interface", "socketcand",
               "--host", "127.0.0.1", "--port", str(port), "--channel", "can0",
               "--reboot-every", "0.7"])
        assert pump(d, lambda ev: d.panel_state == NodeState.OPERATIONAL, events)
        d.leds(green=1)
        d.show(3, level=1, cell_state=CellState.RUNNING, job=1)  # T3: 0.4 s / 0.25 = 1.6 s
        booted = d.counters["boot_ups"]
        # it reboots (display lost) before the work is done; started again and shown the task
        # again each time, the operator presses DONE in the end
        assert pump(d, lambda ev: bool(presses(ev)), events)
        assert presses(events)[0].task == 3
        assert d.counters["boot_ups"] - booted >= 2 and d.counters["nmt_starts"] >= 3
        assert not [e for e in events if isinstance(e, PanelLost)]
    finally:
        d.close()
