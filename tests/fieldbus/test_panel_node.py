"""The simulated panel node's CiA 301 rules, frame by frame in-process (its wire tests run it
over the hub): the NMT state machine, what each reset forgets, PDOs only when operational.
Frames in and out are written by hand from DESIGN §7.2.
"""

from __future__ import annotations

import can

from drivers.panel_codec import Button, PanelCodec
from sim_bus.panel_node import PanelNode


def msg(arb: int, data: bytes) -> can.Message:
    return can.Message(arbitration_id=arb, data=data, is_extended_id=False)


def rig() -> tuple[PanelNode, list[tuple[int, bytes]]]:
    out: list[tuple[int, bytes]] = []
    node = PanelNode(PanelCodec(0x15), lambda arb, data: out.append((arb, data)))
    node.step(0.0)
    return node, out


def test_boot_preop_start_stop_and_heartbeats() -> None:
    node, out = rig()
    assert out == [(0x715, b"\x00")] and node.state == 0x7F  # boot-up, then pre-operational
    node.step(0.21)
    assert out[-1] == (0x715, b"\x7f")
    node.receive(msg(0x000, bytes([0x01, 0x16])), 0.25)  # another node's start
    assert node.state == 0x7F
    node.receive(msg(0x000, bytes([0x01, 0x00])), 0.25)  # all nodes
    node.step(0.42)
    assert node.state == 0x05 and out[-1] == (0x715, b"\x05")
    node.receive(msg(0x000, bytes([0x02, 0x15])), 0.45)
    node.step(0.63)
    assert node.state == 0x04 and out[-1] == (0x715, b"\x04")
    assert not node.send_button(Button(1, 1, 0, 1))  # stopped: no TPDO
    node.receive(msg(0x000, bytes([0x80, 0x15])), 0.65)
    assert node.state == 0x7F


def test_resets_and_what_they_forget() -> None:
    node, out = rig()
    node.receive(msg(0x615, bytes([0x2B, 0x17, 0x10, 0x00, 50, 0, 0, 0])), 0.1)  # 0x1017 := 50
    assert out[-1] == (0x595, bytes([0x60, 0x17, 0x10, 0, 0, 0, 0, 0]))
    node.receive(msg(0x000, bytes([0x01, 0x15])), 0.1)
    node.receive(msg(0x315, bytes([3, 0, 1, 1, 1, 0, 0])), 0.1)
    node.receive(msg(0x215, bytes([1, 0, 0, 0, 0, 0, 0])), 0.1)
    assert node.display is not None and node.display.task == 3 and node.leds.red == 1
    out.clear()
    node.receive(msg(0x000, bytes([0x82, 0x15])), 0.2)  # reset communication
    assert out == [(0x715, b"\x00")] and node.state == 0x7F
    assert node.display is not None and node.display.task == 3  # application data kept
    node.step(0.35)
    assert len(out) == 1  # 0x1017 back to its 200 ms: no beat yet (at 50 ms: three)
    node.step(0.41)
    assert out[1:] == [(0x715, b"\x7f")]
    node.receive(msg(0x000, bytes([0x01, 0x15])), 0.4)
    node.receive(msg(0x000, bytes([0x81, 0x15])), 0.5)  # reset node: a power cycle
    assert node.state == 0x7F and node.display is None and node.leds.red == 0
    node.receive(msg(0x315, bytes([3, 0, 1, 1, 1, 0, 0])), 0.5)  # pre-operational: not taken
    assert node.display is None and node.log.pdo_ignored == 1
    assert node.log.boot_ups == 3


def test_short_rpdo_is_emcy_long_is_fine_and_short_nmt_ignored() -> None:
    node, out = rig()
    node.receive(msg(0x000, bytes([0x01])), 0.1)  # NMT of DLC 1: no command
    assert node.state == 0x7F
    node.receive(msg(0x000, bytes([0x01, 0x15, 0xFF])), 0.1)  # extra byte: fine
    assert node.state == 0x05
    out.clear()
    node.receive(msg(0x315, bytes([3, 0, 1, 1])), 0.2)
    assert out == [(0x095, bytes([0x10, 0x82, 0x11, 7, 0, 0, 0, 0]))] and node.display is None
    node.receive(msg(0x315, bytes([3, 0, 1, 1, 1, 9, 0, 0xEE])), 0.2)
    assert node.display is not None and node.display.robot_task == 9
    node.receive(msg(0x615, bytes([0x40, 0x17, 0x10])), 0.3)  # SDO of DLC 3: ignored
    assert out[-1][0] != 0x595


def test_heartbeat_period_follows_0x1017_and_a_late_step_sends_one_beat() -> None:
    """The node's heartbeat timer in virtual time (the wire tests cannot time it on a loaded
    machine): 200 ms from the factory, 100 ms once 0x1017 := 100, and a step that comes late
    (the process was not scheduled) sends one beat, not the ones it missed."""
    node, out = rig()

    def beats(t0: float, t1: float) -> int:
        """Beats sent by 10 ms steps in (t0, t1]; steps at odd 5 ms, off every due time."""
        before = len(out)
        for k in range(round(t0 * 1000) + 10, round(t1 * 1000) + 1, 10):
            node.step(k / 1000)
        return sum(1 for arb, _ in out[before:] if arb == 0x715)

    assert beats(0.005, 2.005) == 10  # 2 s / 200 ms
    node.receive(msg(0x615, bytes([0x2B, 0x17, 0x10, 0x00, 100, 0, 0, 0])), 2.005)
    assert out[-1] == (0x595, bytes([0x60, 0x17, 0x10, 0, 0, 0, 0, 0]))
    # 1 s at 100 ms: ten, and at most one more where the new period starts the beat anew
    assert 9 <= beats(2.005, 3.005) <= 11
    assert beats(3.005, 4.005) == 10
    before = len(out)
    node.step(4.555)  # 550 ms late: five beats were due
    assert out[before:] == [(0x715, b"\x7f")]
    # then every 100 ms from the late beat (CiA 301: the next one a period after it, at
    # 4.655 ... 5.555), never the five missed
    assert beats(4.555, 5.555) == 10
