"""Bus supervision in the panel driver (DESIGN §7.2): error frames are classified (SocketCAN's
error classes), reported once a second per kind; bus-off restarts the interface and counts as
a lost panel with the reason, until the panel is heard again."""

from __future__ import annotations

import time
import uuid

import can
import pytest

from drivers.panel_buserrors import classify
from drivers.panel_can import CanPanel
from drivers.panel_events import PanelBusError, PanelLost, PanelOnline

pytestmark = pytest.mark.timeout(60)


@pytest.mark.parametrize(("can_id", "data", "state"), [
    (0x40, b"\x00", "bus_off"),
    (0x04, bytes([0, 0x20, 0, 0, 0, 0, 0, 0]), "error_passive"),
    (0x04, bytes([0, 0x08, 0, 0, 0, 0, 0, 0]), "error_warning"),
    (0x04, b"\x00", "error_passive"),  # socketcand: the class only
    (0x100, b"\x00", "restarted"),
    (0x08, b"\x00", "error"),
    (0x44, b"\x00", "bus_off"),  # the most severe class wins
])
def test_error_frames_are_classified(can_id: int, data: bytes, state: str) -> None:
    assert classify(can_id, data).state == state


def test_bus_off_restarts_the_interface_and_the_panel_comes_back() -> None:
    channel = f"be-{uuid.uuid4().hex[:8]}"
    peer = can.Bus(interface="virtual", channel=channel)
    opened: list[int] = []

    def factory() -> can.BusABC:
        opened.append(1)
        return can.Bus(interface="virtual", channel=channel)

    driver = CanPanel(factory, [1, 2], node=0x15, sdo_setup=False)
    events: list = []
    try:
        driver.start()

        def beat_until(cond, timeout=10.0):
            end = time.monotonic() + timeout
            while time.monotonic() < end:
                peer.send(can.Message(arbitration_id=0x715, data=b"\x05", is_extended_id=False))
                events.extend(driver.poll())
                if cond():
                    return
                time.sleep(0.05)
            raise AssertionError("not reached")

        beat_until(lambda: driver.online)
        before = len(opened)
        peer.send(can.Message(arbitration_id=0x04, data=bytes([0, 0x10, 0, 0, 0, 0, 0, 0]),
                              is_error_frame=True, is_extended_id=True))
        peer.send(can.Message(arbitration_id=0x40, data=b"\x00", is_error_frame=True,
                              is_extended_id=True))
        beat_until(lambda: any(isinstance(e, PanelLost) for e in events))
        lost = next(e for e in events if isinstance(e, PanelLost))
        assert "bus-off" in lost.reason
        kinds = [e.state for e in events if isinstance(e, PanelBusError)]
        assert kinds == ["error_passive", "bus_off"]
        # restarted (a fresh bus opened after the back-off), and the panel is heard again
        i_lost = events.index(lost)
        beat_until(lambda: any(isinstance(e, PanelOnline) for e in events[i_lost:]))
        assert len(opened) > before and driver.counters["restarts"] == 1
        assert driver.counters["bus_offs"] == 1 and driver.counters["error_frames"] == 2
    finally:
        driver.close()
        peer.shutdown()
