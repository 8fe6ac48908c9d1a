"""The panel driver's in-process back-end (drivers/panel_local.py) against the simulated panel
node, on a virtual clock: the same press events and replies as the CAN back-end over the
socketcand hub for the same frames, and deterministic run to run.

The script below sends hand-written button frames (DESIGN §7.2 TPDO1) and answers what the
driver hands over; what each frame must give is worked out from §7.2 and §12 by hand in
`EXPECTED` (not read off the driver), and both back-ends must give exactly that.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import can

from drivers.panel import ButtonPress, PanelDriver, PanelEvent, PanelLost
from drivers.panel_can import CanPanel
from drivers.panel_codec import (
    Button,
    ButtonCommand,
    CellState,
    NodeState,
    PanelCodec,
    Reply,
    ReplyResult,
)
from drivers.panel_events import PanelAnswered, PanelConfigured
from drivers.panel_keypad import DEFAULT_EDS, KeypadConfig
from drivers.panel_link import open_bus
from drivers.panel_local import LocalPanel
from sim_bus.keypad_node import KeypadNode
from sim_bus.panel_node import PanelNode

P = 0x15
NUMBERS = (1, 2, 3, 40)
DONE, DELEGATE, REASSIGN = ButtonCommand.DONE, ButtonCommand.DELEGATE, ButtonCommand.REASSIGN
A = ReplyResult


@dataclass
class Rig:
    """A driver, the panel node it talks to, and a way to let time pass."""

    driver: PanelDriver
    node: Any  # PanelNode, KeypadNode
    step: Callable[[], None]  # one scan (10 ms of time, real or virtual)
    events: list[PanelEvent] = field(default_factory=list)

    def until(self, cond: Callable[[], bool], seconds: float = 20.0) -> bool:
        for _ in range(int(seconds / 0.01)):  # a hang guard, in scans
            self.step()
            self.events.extend(self.driver.poll())
            if cond():
                return True
        return False

    def presses(self) -> list[ButtonPress]:
        return [e for e in self.events if isinstance(e, ButtonPress)]


def local_rig() -> Rig:
    clock = [100.0]
    d = LocalPanel(NUMBERS, lambda send: PanelNode(PanelCodec(P), send), node=P,
                   clock=lambda: clock[0])

    def step() -> None:
        clock[0] = round(clock[0] + 0.01, 6)

    assert isinstance(d.peer, PanelNode)
    return Rig(d, d.peer, step)


def run_script(rig: Rig) -> list[tuple[Any, ...]]:
    """The frames of the script, in order, each waited for; what the driver said and what
    the node saw, without times."""
    d, node = rig.driver, rig.node
    d.start()
    assert rig.until(lambda: d.panel_state == NodeState.OPERATIONAL and node.operational)
    d.show(40, level=1, cell_state=CellState.RUNNING, job=1, robot_task=3)
    assert rig.until(lambda: node.display is not None and node.display.task == 40)
    d.set_context(40, 3)
    assert rig.until(lambda: True)  # the context is in

    def send(b: Button) -> None:
        assert node.send_button(b)

    def replied(n: int) -> bool:
        return len(node.replies) >= n

    send(Button(DONE, 40, 0, 1))  # a press: answered accepted
    assert rig.until(lambda: len(rig.presses()) == 1)
    d.answer(rig.presses()[0], A.ACCEPTED)
    assert rig.until(lambda: replied(1))
    send(Button(DONE, 40, 0, 1))  # the same seq within 2 s: a duplicate, changes nothing
    assert rig.until(lambda: replied(2))
    send(Button(DELEGATE, 99, 1, 2))  # no task 99: unknown task
    assert rig.until(lambda: replied(3))
    send(Button(REASSIGN, 0, 2, 3))  # implicit: the robot's task 3; refused by the chart
    assert rig.until(lambda: len(rig.presses()) == 2)
    d.answer(rig.presses()[1], A.NOT_ALLOWED_NOW)
    assert rig.until(lambda: replied(4))
    send(Button(DONE, 0, 3, 1))  # implicit: the human's 40; not answered within 1 s
    assert rig.until(lambda: replied(5))  # NO_ANSWER, then the late answer counts
    d.answer(rig.presses()[2], A.ACCEPTED)
    assert rig.until(lambda: replied(6))
    node.network.send_message(0x180 + P, bytes([7, 1, 0, 4, 1]))  # unknown command 7
    assert rig.until(lambda: replied(7))
    assert not rig.until(lambda: replied(8), seconds=0.3)  # nothing more comes
    said = [(type(e).__name__, *_without_time(e)) for e in rig.events
            if isinstance(e, ButtonPress | PanelAnswered)]
    return said + [("reply", r) for r in node.replies]


def _without_time(e: ButtonPress | PanelAnswered) -> tuple[Any, ...]:
    if isinstance(e, ButtonPress):
        return (e.command, e.task, e.seq, e.key, e.implicit)
    return (e.command, e.task, e.seq, e.result)


EXPECTED = [
    ("ButtonPress", DONE, 40, 0, 1, False),
    ("PanelAnswered", 1, 40, 0, A.DUPLICATE),
    ("PanelAnswered", 2, 99, 1, A.UNKNOWN_TASK),
    ("ButtonPress", REASSIGN, 3, 2, 3, True),
    ("ButtonPress", DONE, 40, 3, 1, True),
    ("PanelAnswered", 7, 1, 4, A.NOT_ALLOWED_NOW),
    ("reply", Reply(1, 40, 0, A.ACCEPTED)),
    ("reply", Reply(1, 40, 0, A.DUPLICATE)),
    ("reply", Reply(2, 99, 1, A.UNKNOWN_TASK)),
    ("reply", Reply(3, 0, 2, A.NOT_ALLOWED_NOW)),  # the wire's task echoed: 0 (implicit)
    ("reply", Reply(1, 0, 3, A.NO_ANSWER)),
    ("reply", Reply(1, 0, 3, A.ACCEPTED)),  # the late answer: the one that counts
    ("reply", Reply(7, 1, 4, A.NOT_ALLOWED_NOW)),
]


def test_local_back_end_gives_the_worked_replies_and_is_deterministic() -> None:
    first, second = local_rig(), local_rig()
    assert run_script(first) == EXPECTED
    assert run_script(second) == EXPECTED
    assert first.events == second.events  # times too: nothing depends on the machine
    c = first.driver.counters
    assert (c["duplicates"], c["unknown_task"], c["unanswered"], c["late_answers"]) == (1, 1,
                                                                                        1, 1)
    assert c["internal_errors"] == 0 and c["presses"] == 3
    assert (c["sdo_writes"], c["sdo_failures"]) == (2, 0)  # 0x1017, 0x1016: in the step
    assert first.node.node.sdo[0x1016][1].raw == (0x01 << 16) | 1000  # the node has them


def test_can_back_end_over_the_hub_gives_the_same(hub: Any) -> None:
    port = hub.info["port"]
    opts = {"interface": "socketcand", "channel": "can0", "host": "127.0.0.1", "port": port}
    bus = can.Bus(**opts)
    node = PanelNode(PanelCodec(P), lambda arb, data: bus.send(
        can.Message(arbitration_id=arb, data=data, is_extended_id=False)))
    d = CanPanel(lambda: open_bus(opts), NUMBERS, node=P)

    def step() -> None:  # the node's own loop, on real time
        time.sleep(0.01)
        now = time.monotonic()
        while (m := bus.recv(timeout=0)) is not None:
            node.receive(m, now)
        node.step(now)

    try:
        assert run_script(Rig(d, node, step)) == EXPECTED
        assert d.counters["internal_errors"] == 0
    finally:
        d.close()
        bus.shutdown()


def test_local_panel_lost_when_unplugged_and_found_again() -> None:
    rig = local_rig()
    d = rig.driver
    assert isinstance(d, LocalPanel)
    assert rig.until(lambda: d.online)
    d.connected = False
    assert rig.until(lambda: any(isinstance(e, PanelLost) for e in rig.events), seconds=3)
    lost = next(e for e in rig.events if isinstance(e, PanelLost))
    assert lost.reason.startswith(f"no heartbeat from panel node {P:#04x} for 1.0 s")
    assert not d.online and d.status.reason == f"no heartbeat from panel node {P:#04x}"
    d.connected = True
    assert rig.until(lambda: d.panel_state == NodeState.OPERATIONAL)
    assert d.status.reason == "" and d.node == P


def test_local_virtual_time_may_skip() -> None:
    """`cellctl sim` skips the scans in which nothing happens: a poll long after the last
    one finds the panel still there (its heartbeat comes in before supervision looks)."""
    clock = [0.0]
    d = LocalPanel(NUMBERS, lambda send: PanelNode(PanelCodec(P), send), clock=lambda: clock[0])
    for t in (0.0, 0.25, 0.5):
        clock[0] = t
        d.poll()
    assert d.panel_state == NodeState.OPERATIONAL
    for t in (40.0, 300.0, 301.0):
        clock[0] = t
        d.show(1, level=1, cell_state=CellState.RUNNING, job=1)  # an output first, then poll
        assert not any(isinstance(e, PanelLost) for e in d.poll())
    assert d.online


def test_local_keypad_profile_set_up_over_sdo_and_driven_by_its_keys() -> None:
    """The keypad profile in-process: the SDO set-up in the step (the keypad says nothing
    until 0x1017 is written), presses as rising edges, answers on the LEDs."""
    keys = {"done": 1, "delegate": 2, "reassign": 3, "next_task": 4, "prev_task": 5}
    clock = [0.0]
    d = LocalPanel((*NUMBERS, 4), lambda send: KeypadNode(P, send), node=P,
                   clock=lambda: clock[0],
                   keypad=KeypadConfig(eds=DEFAULT_EDS, keys=keys, debounce_s=0.05))
    node = d.peer
    assert isinstance(node, KeypadNode)

    def step() -> None:
        clock[0] = round(clock[0] + 0.01, 6)

    rig = Rig(d, node, step)
    assert rig.until(lambda: d.panel_state == NodeState.OPERATIONAL)
    steps = next(e for e in rig.events if isinstance(e, PanelConfigured)).steps
    assert [s["step"] for s in steps][-2:] == ["0x1016:1", "0x1017:0"]
    assert all(s["ok"] for s in steps), steps
    d.show(2, level=1, cell_state=CellState.RUNNING, job=1, robot_task=3)
    d.set_context(2, 3, (4,))
    assert rig.until(lambda: node.leds["green"] == 0b11111)  # all five keys may be pressed

    def press(key: int) -> None:
        node.key(key, True)
        assert rig.until(lambda: True, seconds=0.1)
        node.key(key, False)
        assert rig.until(lambda: True, seconds=0.1)

    press(1)
    assert [(p.message, p.task, p.key) for p in rig.presses()] == [("done", 2, 1)]
    d.answer(rig.presses()[0], A.NOT_ALLOWED_NOW)
    assert rig.until(lambda: node.colour(1) == "red", seconds=0.1)  # refused: a red flash
    assert rig.until(lambda: node.colour(1) == "green", seconds=1.0)  # then lit again
    press(4)  # next_task: DELEGATE names task 4
    press(2)
    assert [(p.message, p.task) for p in rig.presses()][1:] == [("delegate", 4)]
    assert rig.until(lambda: node.colour(2) == "blue", seconds=1.5)  # no answer in 1 s
    assert d.counters["unanswered"] == 1 and d.counters["internal_errors"] == 0


def test_local_panel_from_the_cell_file(fast_cell: Any) -> None:
    """What the harness writes: the driver from the cell's `[panel]`, the node behind it; an
    operator's press (the node numbers it) is the driver's press, its answer the node's."""
    clock = [0.0]
    d = LocalPanel.from_cell(fast_cell, lambda send: PanelNode(PanelCodec(P), send),
                             clock=lambda: clock[0])
    node = d.peer
    assert isinstance(node, PanelNode) and d.node == P and d.heartbeat_timeout_s == 0.6
    rig = Rig(d, node, lambda: clock.__setitem__(0, round(clock[0] + 0.01, 6)))
    assert rig.until(lambda: d.panel_state == NodeState.OPERATIONAL)
    d.show(40, level=1, cell_state=CellState.RUNNING, job=1)
    sent = [node.press(DONE, 0), node.press(DONE, 40)]  # implicit, then named; seq 0, 1
    events = d.poll()  # the frames reach the driver in this scan
    assert [(p.task, p.seq, p.implicit) for p in events if isinstance(p, ButtonPress)] == [
        (40, 0, True), (40, 1, False)]
    assert [(b.seq, b.key) for b in sent] == [(0, 1), (1, 1)]
    first = next(p for p in events if isinstance(p, ButtonPress))
    d.answer(first, A.ACCEPTED)
    assert node.replies == [Reply(1, 0, 0, A.ACCEPTED)]  # at once: no scan in between


def test_a_long_shifts_job_position_wraps_on_its_display_byte() -> None:
    """DESIGN §7.2 gives the job's position (b4) and the level (b2) one byte each, while a
    shift may run 100 000 jobs (§12): job 353 is shown as 98 (353 − 255), level 300 as 45,
    job 255 as 255 — the frame always encodes, the display keeps changing."""
    clock = [0.0]
    d = LocalPanel(NUMBERS, lambda send: PanelNode(PanelCodec(P), send), clock=lambda: clock[0])
    for t in (0.0, 0.25, 0.5):
        clock[0] = t
        d.poll()
    assert isinstance(d.peer, PanelNode)
    for job, level, shown_job, shown_level in ((255, 1, 255, 1), (353, 300, 98, 45),
                                               (256, 255, 1, 255)):
        clock[0] += 0.1
        d.show(40, level=level, cell_state=CellState.RUNNING, job=job)
        d.poll()
        assert d.peer.display is not None
        assert (d.peer.display.job, d.peer.display.level) == (shown_job, shown_level)
        assert d.peer.display.task == 40
