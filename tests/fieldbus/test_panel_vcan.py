"""The panel driver against the simulated operator over kernel SocketCAN `vcan0`: the same
end-to-end checks as over the simulated hub, on the interface the cell PC uses. Skipped, with
the reason, on machines without vcan0 (as here: no vcan module in this container).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import can

from cellctl.core.cellfile import load_cell
from drivers.panel import ButtonPress, PanelDriver, PanelEvent, PanelLost, PanelOnline
from drivers.panel_can import CanPanel
from drivers.panel_codec import CellState, NodeState, PanelCodec, Reply, ReplyResult

DATA = Path(__file__).resolve().parent / "data"
CELL = DATA / "fast_cell.toml"


def pump(d: PanelDriver, until: Callable[[list[PanelEvent]], bool], events: list[PanelEvent],
         timeout: float = 30.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        events.extend(d.poll())
        if until(events):
            return True
        time.sleep(0.01)
    return False


def operator(spawn: Any, opts: dict[str, str]) -> Any:
    return spawn(["sim-panel", "--cell", str(CELL), "--speed", "2",
                  "--interface", opts["interface"], "--channel", opts["channel"]])


def driver(opts: dict[str, str]) -> PanelDriver:
    numbers = [t.number for t in load_cell(CELL).tasks.values()]
    return CanPanel(lambda: can.Bus(**opts), numbers, node=0x15, heartbeat_timeout_s=0.6)


def test_done_end_to_end_over_vcan0(vcan0: dict[str, str], spawn: Any) -> None:
    sniffer = can.Bus(**vcan0)
    d = driver(vcan0)
    events: list[PanelEvent] = []
    try:
        operator(spawn, vcan0)
        assert pump(d, lambda ev: d.panel_state == NodeState.OPERATIONAL, events)
        d.show(40, level=1, cell_state=CellState.RUNNING, job=1)
        assert pump(d, lambda ev: any(isinstance(e, ButtonPress) for e in ev), events)
        press = next(e for e in events if isinstance(e, ButtonPress))
        assert press.message == "done" and press.task == 40
        d.answer(press, ReplyResult.ACCEPTED)
        codec = PanelCodec()
        reply = None
        deadline = time.monotonic() + 30  # a hang guard
        while reply is None and time.monotonic() < deadline:
            m = sniffer.recv(0.1)
            if m is not None and m.arbitration_id == codec.frame_id("Reply"):
                reply = codec.decode(m.arbitration_id, m.data)
        assert reply == Reply(1, 40, press.seq, ReplyResult.ACCEPTED)
    finally:
        d.close()
        sniffer.shutdown()


def test_panel_lost_and_regained_over_vcan0(vcan0: dict[str, str], spawn: Any) -> None:
    d = driver(vcan0)
    events: list[PanelEvent] = []
    try:
        first = operator(spawn, vcan0)
        assert pump(d, lambda ev: d.panel_state == NodeState.OPERATIONAL, events)
        events.clear()
        first.kill()
        assert pump(d, lambda ev: any(isinstance(e, PanelLost) for e in ev), events)
        events.clear()
        operator(spawn, vcan0)
        assert pump(d, lambda ev: any(isinstance(e, PanelOnline) for e in ev), events)
        assert pump(d, lambda ev: d.panel_state == NodeState.OPERATIONAL, events)
    finally:
        d.close()
