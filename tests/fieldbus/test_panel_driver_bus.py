"""The panel driver on a real python-can bus with a set clock: python-can's in-process
`virtual` interface, and kernel `vcan0` where it exists (skipped here with the reason).

The peer is a plain python-can bus writing raw frames, so every rule of §7.2 is checked at
the frame level: NMT start in answer to a pre-operational heartbeat, heartbeats and
supervision, PDOs only to an operational node, replies for every button frame, duplicates
within 2 s, implicit task 0, unknown tasks, short and long frames, EMCY, display and LEDs.
The driver's I/O runs in its own threads: the clock here only says what time it is, the
tests wait (bounded) for what the threads do.
"""

from __future__ import annotations

import time
import uuid
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

import can
import pytest

from drivers.panel import ButtonPress, PanelDriver, PanelEmergency, PanelLost, PanelOnline
from drivers.panel_can import CanPanel
from drivers.panel_codec import ButtonCommand, CellState, NodeState, ReplyResult

NUMBERS = (1, 2, 3, 40)
P = 0x15
# DESIGN §7.2 for P = 0x15, written out by hand (not from the codec under test)
NMT, HB_C, HB_P, EMCY, BUTTON, LEDS, DISPLAY, REPLY = (
    0x000, 0x701, 0x715, 0x095, 0x195, 0x215, 0x315, 0x415)
DLC = {NMT: 2, HB_C: 1, LEDS: 7, DISPLAY: 7, REPLY: 5, 0x615: 8}


class Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def wait_until(cond: Callable[[], bool], timeout: float = 30.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if cond():
            return True
        time.sleep(0.005)
    return bool(cond())


def button(cmd: int, task: int, seq: int, key: int = 1) -> bytes:
    return bytes([cmd, task & 0xFF, task >> 8, seq, key])


@dataclass
class Rig:
    driver: PanelDriver
    peer: can.BusABC
    clock: Clock
    seen: list[can.Message] = field(default_factory=list)
    events: list[object] = field(default_factory=list)

    def send(self, arb: int, data: bytes) -> None:
        self.peer.send(can.Message(arbitration_id=arb, data=data, is_extended_id=False))

    def beat(self, state: int = NodeState.OPERATIONAL) -> None:
        self.send(HB_P, bytes([state]))

    def pump(self) -> None:
        while (m := self.peer.recv(0)) is not None:
            assert m.dlc == DLC[m.arbitration_id] and not m.is_extended_id, m
            self.seen.append(m)
        self.events += self.driver.poll()

    def wait(self, cond: Callable[[], bool], timeout: float = 30.0) -> None:
        def step() -> bool:
            self.pump()
            return cond()
        assert wait_until(step, timeout), f"not reached; saw {self.frames()[-6:]}"

    def frames(self, arb: int | None = None) -> list[tuple[int, bytes]]:
        return [(m.arbitration_id, bytes(m.data)) for m in self.seen
                if arb is None or m.arbitration_id == arb]

    def replies(self) -> list[bytes]:
        return [d for _, d in self.frames(REPLY)]

    def presses(self) -> list[ButtonPress]:
        return [e for e in self.events if isinstance(e, ButtonPress)]

    def advance(self, dt: float) -> None:
        """Move the driver's clock on, and let the worker see it (it ticks every 20 ms)."""
        self.clock.t += dt
        time.sleep(0.06)
        self.pump()

    def alive(self, seconds: float) -> None:
        """Let clock time pass with the panel beating every 200 ms."""
        for _ in range(round(seconds / 0.2)):
            n = self.driver.counters["heartbeats"]
            self.beat()
            self.wait(lambda n=n: self.driver.counters["heartbeats"] > n)
            self.advance(0.2)


@pytest.fixture(params=["virtual", "vcan0"])
def rig(request: pytest.FixtureRequest) -> Iterator[Rig]:
    if request.param == "vcan0":
        opts = request.getfixturevalue("vcan0")  # skips, with the reason, where it is absent
    else:
        opts = {"interface": "virtual", "channel": f"panel-{uuid.uuid4().hex}"}
    clock = Clock()
    driver = CanPanel(lambda: can.Bus(**opts), NUMBERS, node=P, heartbeat_timeout_s=1.0,
                         clock=clock, sdo_setup=False)
    peer = can.Bus(**opts)
    r = Rig(driver, peer, clock)
    try:
        yield r
    finally:
        driver.close()
        peer.shutdown()


def online(r: Rig) -> None:
    r.driver.start()
    r.wait(lambda: r.driver.counters["opens"] == 1)
    r.beat(NodeState.PRE_OPERATIONAL)
    r.wait(lambda: any(isinstance(e, PanelOnline) for e in r.events)
           and (NMT, bytes([1, P])) in r.frames())
    r.beat(NodeState.OPERATIONAL)
    r.wait(lambda: r.driver.status.state == NodeState.OPERATIONAL)
    r.seen.clear()


def test_nmt_start_then_display_and_leds_only_to_an_operational_node(rig: Rig) -> None:
    rig.driver.show(2, level=1, cell_state=CellState.PLANNING, job=3, robot_task=40)
    rig.driver.leds(red=1, green=6, blue=0, blink=2)
    rig.driver.start()
    # the controller's heartbeat from its own timer, DLC 1, state 0x05
    rig.wait(lambda: len(rig.frames(HB_C)) >= 3)
    assert all(d == b"\x05" for _, d in rig.frames(HB_C))
    assert not rig.frames(DISPLAY) and not rig.frames(LEDS)  # no panel heard: no PDOs
    rig.beat(NodeState.PRE_OPERATIONAL)
    rig.wait(lambda: bool(rig.frames(LEDS)))
    ids = [i for i, _ in rig.frames() if i != HB_C]
    first = ids.index(DISPLAY)  # NMT start first (a silent node is started too), then PDOs
    assert NMT in ids[:first] and set(ids[:first]) == {NMT} and ids[first + 1] == LEDS
    assert rig.frames(NMT)[0][1] == bytes([0x01, P])
    # b0-1 task 2, b2 level 1, b3 planning (4), b4 job 3, b5-6 the robot's task 40
    assert rig.frames(DISPLAY)[0][1] == bytes([2, 0, 1, 4, 3, 40, 0])
    assert rig.frames(LEDS)[0][1] == bytes([1, 0, 6, 0, 0, 0, 2])
    # still pre-operational: started again, and after a reboot (boot-up) at once
    rig.seen.clear()
    rig.beat(NodeState.PRE_OPERATIONAL)
    rig.advance(0.6)
    rig.beat(NodeState.PRE_OPERATIONAL)
    rig.wait(lambda: (NMT, bytes([1, P])) in rig.frames())
    rig.beat(NodeState.OPERATIONAL)
    rig.wait(lambda: rig.driver.status.state == NodeState.OPERATIONAL)
    rig.seen.clear()
    rig.beat(NodeState.BOOT)
    rig.wait(lambda: bool(rig.frames(DISPLAY)) and bool(rig.frames(LEDS)))
    assert rig.frames()[0][0] in (NMT, HB_C) and (NMT, bytes([1, P])) in rig.frames()
    assert rig.driver.counters["boot_ups"] == 1


def test_button_press_answer_and_every_frame_replied(rig: Rig) -> None:
    online(rig)
    rig.send(BUTTON, button(ButtonCommand.DONE, 1, 7))
    rig.wait(lambda: bool(rig.presses()))
    ev = rig.presses()
    assert len(ev) == 1 and ev[0].message == "done" and ev[0].task == 1 and not ev[0].implicit
    rig.driver.answer(ev[0], ReplyResult.ACCEPTED)
    rig.wait(lambda: bool(rig.replies()))
    assert rig.replies() == [bytes([1, 1, 0, 7, 0])]
    # the same seq again within 2 s: a duplicate, answered 4, no new press
    rig.alive(1.0)
    rig.seen.clear()
    rig.send(BUTTON, button(ButtonCommand.DONE, 1, 7))
    rig.wait(lambda: bool(rig.replies()))
    assert rig.replies() == [bytes([1, 1, 0, 7, 4])] and len(rig.presses()) == 1
    # ... after 2 s the seq is new again
    rig.alive(1.0)
    rig.seen.clear()
    rig.send(BUTTON, button(ButtonCommand.DELEGATE, 40, 7, 2))
    rig.wait(lambda: len(rig.presses()) == 2)
    assert (rig.presses()[1].message, rig.presses()[1].task) == ("delegate", 40)
    # not answered by the controller within 1 s: the driver says "no answer, try again" (5,
    # DESIGN §12), never a refusal ...
    rig.alive(1.0)
    rig.wait(lambda: bool(rig.replies()))
    assert rig.replies() == [bytes([2, 40, 0, 7, 5])]
    assert rig.driver.counters["unanswered"] == 1
    # ... and the controller's own answer, late, is sent all the same: it is the one that counts
    rig.seen.clear()
    rig.driver.answer(rig.presses()[1], ReplyResult.AGENT_NOT_ABLE)
    rig.wait(lambda: bool(rig.replies()))
    assert rig.replies() == [bytes([2, 40, 0, 7, 2])]
    assert rig.driver.counters["late_answers"] == 1
    assert rig.driver.counters["duplicates"] == 1


def test_implicit_task_zero_and_unknown_tasks(rig: Rig) -> None:
    online(rig)
    rig.send(BUTTON, button(ButtonCommand.DONE, 0, 1))  # no current human task: not allowed
    rig.wait(lambda: bool(rig.replies()))
    assert rig.replies() == [bytes([1, 0, 0, 1, 3])] and not rig.presses()
    rig.driver.show(3, level=2, job=1, robot_task=2)
    rig.send(BUTTON, button(ButtonCommand.DELEGATE, 0, 2, 2))
    rig.send(BUTTON, button(ButtonCommand.REASSIGN, 0, 3, 3))
    rig.wait(lambda: len(rig.presses()) == 2)
    assert [(e.message, e.task, e.implicit) for e in rig.presses()] == [
        ("delegate", 3, True), ("reassign", 2, True)]
    for e in rig.presses():
        rig.driver.answer(e, ReplyResult.AGENT_NOT_ABLE)
    rig.wait(lambda: len(rig.replies()) == 3)
    assert rig.replies()[1:] == [bytes([2, 0, 0, 2, 2]), bytes([3, 0, 0, 3, 2])]  # wire task 0
    rig.driver.set_context(human_task=None, robot_task=None)
    rig.send(BUTTON, button(ButtonCommand.REASSIGN, 0, 4, 3))
    rig.send(BUTTON, button(ButtonCommand.DONE, 999, 5))
    rig.wait(lambda: len(rig.replies()) == 5)
    assert rig.replies()[3:] == [bytes([3, 0, 0, 4, 3]), bytes([1, 0xE7, 0x03, 5, 1])]
    assert rig.driver.counters["unknown_task"] == 1
    assert rig.driver.counters["task0_not_allowed"] == 2


def test_short_frames_ignored_long_frames_taken_bad_values_answered(rig: Rig) -> None:
    online(rig)
    rig.send(BUTTON, b"\x01\x01\x00\x09")  # DLC 4: shorter than the mapping, ignored
    rig.send(BUTTON, b"")  # DLC 0
    rig.send(BUTTON, bytes([9, 1, 0, 10, 0]))  # unknown command: answered "not allowed now"
    rig.send(HB_P, b"")  # heartbeat, DLC 0
    rig.send(HB_P, bytes([0x42]))  # unknown NMT state
    rig.send(0x123, bytes(8))  # an id the panel does not use: ignored
    rig.peer.send(can.Message(arbitration_id=BUTTON, is_extended_id=True, data=bytes(8)))
    rig.send(BUTTON, button(ButtonCommand.DONE, 2, 11) + b"\xAA\xBB\xCC")  # extra bytes: fine
    rig.wait(lambda: bool(rig.presses()))
    assert [(p.task, p.seq) for p in rig.presses()] == [(2, 11)]
    rig.driver.answer(rig.presses()[0], ReplyResult.ACCEPTED)
    rig.wait(lambda: len(rig.replies()) == 2)
    assert rig.replies() == [bytes([9, 1, 0, 10, 3]), bytes([1, 2, 0, 11, 0])]
    c = rig.driver.counters
    assert (c["malformed"], c["bad_length"], c["unknown_command"], c["bad_value"]) == (5, 3, 1, 1)
    assert c["ignored"] == 2 and c["internal_errors"] == 0


def test_emergency_reported_counted_and_reset(rig: Rig) -> None:
    online(rig)
    rig.send(EMCY, bytes([0x10, 0x82, 0x11, 7, 0, 0, 0, 0]))  # 0x8210 PDO length error
    rig.wait(lambda: any(isinstance(e, PanelEmergency) for e in rig.events))
    em = [e for e in rig.events if isinstance(e, PanelEmergency)]
    assert em[0].code == 0x8210 and em[0].register == 0x11 and em[0].data == bytes([7, 0, 0, 0, 0])
    assert not em[0].reset and rig.driver.status.emergencies == (0x8210,)
    assert rig.driver.status.last_emergency == em[0]
    rig.send(EMCY, bytes([0x10, 0x82, 0x11]))  # an EMCY shorter than 8: counted, not taken
    rig.send(EMCY, bytes(8))  # error reset
    rig.wait(lambda: len([e for e in rig.events if isinstance(e, PanelEmergency)]) == 2)
    assert rig.driver.status.emergencies == ()
    c = rig.driver.counters
    assert (c["emergencies"], c["emergency_resets"], c["bad_length"]) == (1, 1, 1)


def test_heartbeat_supervision_lost_and_regained(rig: Rig) -> None:
    online(rig)
    rig.alive(1.6)  # the panel beats every 200 ms: stays online
    assert not [e for e in rig.events if isinstance(e, PanelLost)]
    rig.advance(0.5)
    assert not [e for e in rig.events if isinstance(e, PanelLost)]
    rig.advance(0.6)
    rig.wait(lambda: any(isinstance(e, PanelLost) for e in rig.events))
    lost = [e for e in rig.events if isinstance(e, PanelLost)]
    assert len(lost) == 1 and "no heartbeat from panel node 0x15" in lost[0].reason
    assert not rig.driver.online and "no heartbeat" in rig.driver.status.reason
    rig.advance(2.0)  # not a socketcand hub: silence is not a reason to reopen
    assert rig.driver.counters["reopens"] == 0 and rig.driver.counters["opens"] == 1
    rig.seen.clear()
    rig.driver.show(1, level=1, job=1)
    rig.advance(0.1)
    assert not rig.frames(DISPLAY)  # lost: no PDOs
    rig.beat(NodeState.PRE_OPERATIONAL)  # the panel rebooted
    rig.wait(lambda: PanelOnline(NodeState.PRE_OPERATIONAL) in rig.events
             and bool(rig.frames(DISPLAY)))
    assert (NMT, bytes([1, P])) in rig.frames()
    assert rig.frames(DISPLAY)[-1][1][:2] == bytes([1, 0])
