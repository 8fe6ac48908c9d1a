"""The keypad profile against canopen's own LocalNode built from the keypad's EDS — not our
simulator: canopen's SDO server takes the set-up, its NMT slave starts heartbeats when 0x1017
is written, its TPDO carries the key bitmask and its RPDO callbacks see the LEDs (DESIGN §7.2
"Profiles", §12 "Keypad profile"). The bus is python-can's in-process `virtual` interface."""

from __future__ import annotations

import struct
import time
import uuid
from collections.abc import Callable

import can
import canopen
import pytest

from drivers.panel import ButtonPress, PanelDriver
from drivers.panel_can import CanPanel
from drivers.panel_codec import CellState, ReplyResult
from drivers.panel_events import PanelConfigured
from drivers.panel_keypad import DEFAULT_EDS, KeypadConfig

NODE = 0x15
KEYS = {"done": 1, "delegate": 2, "reassign": 3, "next_task": 4, "prev_task": 5}
pytestmark = pytest.mark.timeout(60)


def wait(cond: Callable[[], bool], timeout: float = 10.0) -> None:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return
        time.sleep(0.01)
    raise AssertionError("condition not reached in time")


@pytest.fixture()
def rig():
    channel = f"kp-{uuid.uuid4().hex[:8]}"
    net = canopen.Network()
    net.connect(interface="virtual", channel=channel, receive_own_messages=False)
    local = canopen.LocalNode(NODE, canopen.import_od(str(DEFAULT_EDS), NODE))
    net.add_node(local)
    local.nmt.state = "PRE-OPERATIONAL"  # a node that booted before the controller
    cfg = KeypadConfig(eds=DEFAULT_EDS, keys=KEYS, debounce_s=0.05)
    driver = CanPanel(lambda: can.Bus(interface="virtual", channel=channel), [1, 2, 3, 4],
                         node=NODE, keypad=cfg)
    events: list = []
    yield net, local, driver, events
    driver.close()
    net.disconnect()


def poll(driver: PanelDriver, events: list) -> list:
    events += driver.poll()
    return events


def test_keypad_set_up_from_its_eds_and_driven_by_its_keys(rig) -> None:
    net, local, driver, events = rig
    assert local.sdo[0x1017].raw == 0  # from the factory: no heartbeat
    driver.start()
    # the set-up over SDO (mapping, consumer, producer), then the heartbeat, NMT start
    wait(lambda: any(isinstance(e, PanelConfigured) for e in poll(driver, events)))
    steps = next(e for e in events if isinstance(e, PanelConfigured)).steps
    assert all(s["ok"] for s in steps), steps
    assert [s["step"] for s in steps][-2:] == ["0x1016:1", "0x1017:0"]
    assert struct.unpack("<H", local.data_store[0x1017][0])[0] == 200
    assert struct.unpack("<I", local.data_store[0x1016][1])[0] == (0x01 << 16) | 1000
    assert struct.unpack("<I", local.data_store[0x1800][1])[0] == 0x180 + NODE
    wait(lambda: driver.online and local.nmt.state == "OPERATIONAL")
    # the LEDs: canopen's RPDO maps of the LocalNode (read from what the SDO set-up wrote)
    local.rpdo.read(from_od=False)
    seen: list[tuple[int, int, int]] = []
    local.rpdo[1].add_callback(lambda m: seen.append(tuple(int(v.raw) for v in m.map)))
    driver.show(2, level=1, cell_state=CellState.RUNNING, job=1, robot_task=3)
    driver.set_context(2, 3, (4,))
    # done, delegate, reassign, next/prev lit green; nothing red or blue
    want_green = 0b11111
    wait(lambda: any(s == (0, want_green, 0) for s in seen))
    # a press: the rising edge of key 1 in the TPDO (CiA 401 0x6000), held, then released
    local.tpdo.read(from_od=False)
    tpdo = local.tpdo[1]
    keys = [v for v in tpdo.map if v.index == 0x6000]

    def frame(mask: int) -> None:
        for v in keys:
            v.raw = (mask >> 8 * (v.subindex - 1)) & 0xFF
        tpdo.transmit()

    frame(0b1)
    frame(0b1)  # held (auto-repeat): no press
    time.sleep(0.1)
    frame(0)  # the release: no press
    wait(lambda: any(isinstance(e, ButtonPress) for e in poll(driver, events)))
    time.sleep(0.2)
    presses = [e for e in poll(driver, events) if isinstance(e, ButtonPress)]
    assert [(p.message, p.task) for p in presses] == [("done", 2)]
    # accepted: key 1 flashes green; then its answer is gone and it is lit again
    seen.clear()
    driver.answer(presses[0], ReplyResult.ACCEPTED)
    wait(lambda: bool(seen))
    # bounce: two rising edges 10 ms apart are one press
    frame(0b10)
    frame(0)
    frame(0b10)
    frame(0)
    time.sleep(0.3)
    presses = [e for e in poll(driver, events) if isinstance(e, ButtonPress)]
    assert [(p.message, p.task) for p in presses] == [("done", 2), ("delegate", 2)]
    # next_task chooses task 4: DELEGATE names it; not answered within 1 s: blue (no answer)
    time.sleep(0.1)
    frame(0b1000)
    frame(0)
    time.sleep(0.1)
    frame(0b10)
    frame(0)
    wait(lambda: len([e for e in poll(driver, events) if isinstance(e, ButtonPress)]) == 3)
    p3 = [e for e in events if isinstance(e, ButtonPress)][-1]
    assert (p3.message, p3.task) == ("delegate", 4)
    seen.clear()
    wait(lambda: any(s[2] & 0b10 for s in seen), timeout=5)  # key 2 flashes blue
    assert driver.counters["unanswered"] >= 1
