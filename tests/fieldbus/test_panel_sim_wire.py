"""Wire-level tests of `cellctl sim-panel` over `cellctl sim-bus`, driven by a plain python-can
socketcand client playing the controller frame by frame (never the panel driver).

Every frame of §7.2 is exercised: NMT, both heartbeats, display, LEDs, buttons and replies;
the operator works for its scenario duration, presses DONE again when the display still shows
a finished task, and presses the scenario's DELEGATE/REASSIGN keys on their triggers.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import can

from drivers.panel_codec import (
    Button,
    ButtonCommand,
    CellState,
    Display,
    Heartbeat,
    Leds,
    Nmt,
    NodeState,
    PanelCodec,
    Reply,
    ReplyResult,
)

DATA = Path(__file__).resolve().parent / "data"
CELL = DATA / "fast_cell.toml"
Seen = tuple[float, int, object]
HANG_S = 30.0  # how long a wait may take before the test is hung: a guard, never the check
# DESIGN §7.2, written out: what the panel node 0x15 sends, and each frame's DLC
PANEL_DLC = {0x715: 1, 0x195: 5, 0x095: 8, 0x595: 8}


class Controller:
    """A raw controller on the simulated bus: beats every 200 ms while it waits."""

    def __init__(self, port: int, node: int = 0x15) -> None:
        self.bus = can.Bus(interface="socketcand", channel="can0", host="127.0.0.1", port=port)
        self.codec = PanelCodec(node)
        self.seen: list[Seen] = []
        self.raw: list[bytes] = []  # SDO answers, as bytes
        self._next_beat = 0.0
        time.sleep(0.08)

    def send(self, frame: Any) -> None:
        arb, data = self.codec.encode(frame)
        self.bus.send(can.Message(arbitration_id=arb, data=data, is_extended_id=False))

    def wait_for(self, pred: Callable[[Seen], bool], timeout: float = HANG_S) -> Seen:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            now = time.monotonic()
            if now >= self._next_beat:
                self._next_beat = now + 0.2
                self.send(Heartbeat(0x01, NodeState.OPERATIONAL))
            m = self.bus.recv(0.02)
            if m is None:
                continue
            assert m.dlc == PANEL_DLC.get(m.arbitration_id) and not m.is_extended_id, m
            if m.arbitration_id == 0x595:
                self.raw.append(bytes(m.data))
            item = (m.timestamp, m.arbitration_id,  # the hub's time.time() when it got it
                    self.codec.decode(m.arbitration_id, m.data))
            self.seen.append(item)
            if pred(item):
                return item
        raise AssertionError(f"not seen in {timeout} s; saw {[s[1:] for s in self.seen[-8:]]}")

    def button(self, command: int | None = None, task: int | None = None,
               timeout: float = HANG_S) -> tuple[float, Button]:
        def pred(s: Seen) -> bool:
            f = s[2]
            return (isinstance(f, Button) and (command is None or f.command == command)
                    and (task is None or f.task == task))
        t, _, f = self.wait_for(pred, timeout)
        assert isinstance(f, Button)
        return t, f

    def reply(self, b: Button, result: int = ReplyResult.ACCEPTED) -> None:
        self.send(Reply(b.command, b.task, b.seq, result))

    def close(self) -> None:
        self.bus.shutdown()


def heartbeat_state(state: int) -> Callable[[Seen], bool]:
    return lambda s: isinstance(s[2], Heartbeat) and s[2].node == 0x15 and s[2].state == state


def test_operator_follows_the_display_frame_by_frame(hub: Any, spawn: Any) -> None:
    port = hub.info["port"]
    ctl = Controller(port)
    try:
        spawn(["sim-panel", "--cell", str(CELL), "--scenario", str(DATA / "panel_events.toml"),
               "--speed", "2", "--interface", "socketcand", "--host", "127.0.0.1",
               "--port", str(port), "--channel", "can0"])
        ctl.wait_for(heartbeat_state(NodeState.BOOT))  # the boot-up message
        # heartbeats go on in pre-operational (their 200 ms period, late steps and all, is
        # test_panel_node's, in virtual time: wall gaps here are the machine's load)
        beats = [ctl.wait_for(heartbeat_state(NodeState.PRE_OPERATIONAL))[0] for _ in range(4)]
        assert beats == sorted(set(beats)), beats
        # no work before NMT start, even with a task on the display
        ctl.send(Display(1, 1, CellState.RUNNING, 1))
        ctl.send(Nmt(0x01, 0x16))  # another node's start: not ours
        ctl.wait_for(heartbeat_state(NodeState.PRE_OPERATIONAL))
        ctl.send(Nmt(0x01, 0x15))
        ctl.wait_for(heartbeat_state(NodeState.OPERATIONAL))
        # the display sent while pre-operational was not taken (CiA 301: no PDOs then)
        assert not any(isinstance(s[2], Button) for s in ctl.seen)
        ctl.send(Display(1, 1, CellState.RUNNING, 1))
        t_start = time.time()  # the hub stamps frames with its time.time()
        ctl.send(Leds(red=0x1, green=0x2, blue=0x4, blink=0x1))
        # T1: 0.8 s in the scenario, at --speed 2: DONE ~0.4 s after the start
        t_done, done = ctl.button(ButtonCommand.DONE, 1)
        assert t_done - t_start > 0.35  # not before the operator could have done it
        assert done.key == 1
        ctl.reply(done)
        # after_done T1 (+0.1 s): DELEGATE T3, by its task number
        _, delegate = ctl.button(ButtonCommand.DELEGATE, 3)
        assert delegate.seq == (done.seq + 1) % 256 and delegate.key == 2
        ctl.reply(delegate, ReplyResult.AGENT_NOT_ABLE)
        # the display still shows T1, finished: DONE again after ~1 s, a new sequence number
        t_again, again = ctl.button(ButtonCommand.DONE, 1)
        assert again.seq != done.seq and t_again - t_done > 0.8
        # T4 has number 40 on the wire; its on_start event delegates "the current task" (0)
        ctl.send(Display(40, 2, CellState.RUNNING, 1))
        _, implicit = ctl.button(ButtonCommand.DELEGATE, 0)
        _, done40 = ctl.button(ButtonCommand.DONE, 40)
        ctl.reply(done40)
        # job 2 (position 2 in the shift), nothing for the human: `at = 0.2` reassigns T1
        ctl.send(Display(0, 1, CellState.RUNNING, 2))
        t_j2 = time.time()
        t_re, reassign = ctl.button(ButtonCommand.REASSIGN, 1)
        assert reassign.key == 3 and t_re - t_j2 > 0.05
        assert implicit.task == 0
    finally:
        ctl.close()


def test_operator_abandons_a_task_taken_away(hub: Any, spawn: Any) -> None:
    port = hub.info["port"]
    ctl = Controller(port)
    try:
        spawn(["sim-panel", "--cell", str(CELL), "--speed", "1", "--interface", "socketcand",
               "--host", "127.0.0.1", "--port", str(port), "--channel", "can0"])
        for _ in range(2):  # a node hears the bus from a moment after it joined: beat twice
            ctl.wait_for(heartbeat_state(NodeState.PRE_OPERATIONAL))
        ctl.send(Nmt(0x01, 0x15))
        ctl.wait_for(heartbeat_state(NodeState.OPERATIONAL))
        ctl.send(Display(1, 1, CellState.RUNNING, 1))  # T1: 0.5 s
        time.sleep(0.2)
        ctl.send(Display(3, 1, CellState.RUNNING, 1))  # taken away: now T3 (0.4 s)
        t0 = time.monotonic()
        _, b = ctl.button(ButtonCommand.DONE)
        assert b.task == 3 and time.monotonic() - t0 > 0.3
        assert not [s for s in ctl.seen if isinstance(s[2], Button) and s[2].task == 1]
    finally:
        ctl.close()


def test_nmt_states_as_canopen_keeps_them(hub: Any, spawn: Any) -> None:
    # CANopen NMT (CiA 301): 0x01 start → operational (0x05), 0x02 stop → stopped (0x04),
    # 0x80 → pre-operational (0x7F), 0x81 reset node / 0x82 reset communication → the
    # boot-up heartbeat (0x00) then pre-operational, waiting for a start. Work only when
    # operational. Node 0 addresses every node.
    port = hub.info["port"]
    ctl = Controller(port)
    try:
        spawn(["sim-panel", "--cell", str(CELL), "--interface", "socketcand", "--host",
               "127.0.0.1", "--port", str(port), "--channel", "can0"])
        ctl.wait_for(heartbeat_state(0x7F))
        ctl.send(Nmt(0x01, 0x15))
        ctl.wait_for(heartbeat_state(0x05))
        ctl.send(Nmt(0x02, 0x15))
        ctl.wait_for(heartbeat_state(0x04))
        ctl.send(Display(1, 1, CellState.RUNNING, 1))  # T1: 0.5 s for the human
        mark = len(ctl.seen)
        ctl.wait_for(heartbeat_state(0x04))
        for _ in range(5):  # ~1 s stopped: still stopped, no key pressed
            ctl.wait_for(heartbeat_state(0x04))
        ctl.send(Nmt(0x80, 0x00))
        ctl.wait_for(heartbeat_state(0x7F))
        ctl.wait_for(heartbeat_state(0x7F))
        assert not any(isinstance(f, Button) for _, _, f in ctl.seen[mark:])
        assert all(f.state in (0x04, 0x7F) for _, _, f in ctl.seen[mark:]
                   if isinstance(f, Heartbeat) and f.node == 0x15)
        for reset in (0x81, 0x82):
            ctl.send(Nmt(0x01, 0x15))
            ctl.wait_for(heartbeat_state(0x05))
            ctl.send(Nmt(reset, 0x15 if reset == 0x81 else 0x00))
            ctl.wait_for(heartbeat_state(0x00))  # boot-up
            at = len(ctl.seen)
            ctl.wait_for(heartbeat_state(0x7F))
            ctl.wait_for(heartbeat_state(0x7F))
            assert all(f.state == 0x7F for _, _, f in ctl.seen[at:]
                       if isinstance(f, Heartbeat) and f.node == 0x15)
        ctl.send(Nmt(0x01, 0x15))
        ctl.wait_for(heartbeat_state(0x05))
        ctl.send(Display(1, 1, CellState.RUNNING, 1))
        _, done = ctl.button(ButtonCommand.DONE, 1)  # operational again: the person works
        ctl.reply(done)
    finally:
        ctl.close()


def test_unknown_interface_exits_2_and_no_hub_is_a_warning(spawn: Any, dead_port: int,
                                                           tmp_path: Path) -> None:
    r = subprocess.run([sys.executable, "-m", "cellctl", "sim-panel", "--cell", str(CELL),
                        "--interface", "bogus"], capture_output=True, text=True, timeout=30)
    assert r.returncode == 2, r.stderr
    assert "unknown python-can interface 'bogus'" in r.stderr and "socketcand" in r.stderr
    assert '"ready"' not in r.stdout and "Traceback" not in r.stderr
    # no hub listening: up and retrying, and saying so at warning level, not once per retry
    p = spawn(["sim-panel", "--cell", str(CELL), "--interface", "socketcand", "--host",
               "127.0.0.1", "--port", str(dead_port), "--channel", "can0"])

    def warnings() -> list[dict[str, Any]]:
        out = []
        for line in p.stderr().splitlines():
            try:
                rec = json.loads(line)
            except ValueError:
                continue
            if rec.get("severity") == "warning" and "bus not available" in rec.get("event", ""):
                out.append(rec)
        return out

    deadline = time.monotonic() + HANG_S
    while not warnings() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert warnings() and "refused" in warnings()[0]["reason"].lower()
    time.sleep(1.5)  # three more retries (every 0.5 s), still one warning
    assert len(warnings()) == 1 and p.p.poll() is None


def test_nmt_commands_are_the_dbcs() -> None:
    from drivers.panel_codec import NmtCommand, database

    sig = database().get_message_by_name("NMT").get_signal_by_name("NmtCommand")
    assert sig.choices is not None
    assert {int(k): str(v) for k, v in sig.choices.items()} == {
        int(c): c.name for c in NmtCommand}


def _sim(spawn: Any, port: int, *extra: str) -> Any:
    return spawn(["sim-panel", "--cell", str(CELL), "--interface", "socketcand", "--host",
                  "127.0.0.1", "--port", str(port), "--channel", "can0", *extra])


def _raw(ctl: Controller, arb: int, data: bytes) -> None:
    ctl.bus.send(can.Message(arbitration_id=arb, data=data, is_extended_id=False))


def _sdo_answer(s: Seen) -> bool:
    return s[1] == 0x595


def test_sdo_server_heartbeat_period_and_consumer(hub: Any, spawn: Any) -> None:
    # CiA 301 expedited SDO by hand: read 0x1017, write it (heartbeat period), write 0x1016:1
    # (the controller's heartbeat, consumed): its silence is EMCY 0x8130 and pre-operational
    port = hub.info["port"]
    ctl = Controller(port)
    try:
        _sim(spawn, port)
        ctl.wait_for(heartbeat_state(0x7F))
        _raw(ctl, 0x615, bytes([0x40, 0x17, 0x10, 0x00, 0, 0, 0, 0]))  # upload 0x1017
        ctl.wait_for(_sdo_answer)
        assert ctl.raw[-1] == bytes([0x4B, 0x17, 0x10, 0x00, 200, 0, 0, 0])  # u16, 200 ms
        _raw(ctl, 0x615, bytes([0x2B, 0x17, 0x10, 0x00, 100, 0, 0, 0]))  # 0x1017 := 100 ms
        ctl.wait_for(_sdo_answer)
        assert ctl.raw[-1] == bytes([0x60, 0x17, 0x10, 0x00, 0, 0, 0, 0])  # download done
        _raw(ctl, 0x615, bytes([0x40, 0x99, 0x20, 0x00, 0, 0, 0, 0]))  # no such object
        ctl.wait_for(_sdo_answer)
        assert ctl.raw[-1][0] == 0x80 and ctl.raw[-1][4:] == bytes([0, 0, 2, 6])  # abort
        _raw(ctl, 0x615, bytes([0x40, 0x17, 0x10, 0x00, 0, 0, 0, 0]))  # upload 0x1017 again
        ctl.wait_for(_sdo_answer)
        assert ctl.raw[-1] == bytes([0x4B, 0x17, 0x10, 0x00, 100, 0, 0, 0])  # 100 ms now
        # (that the beats then come every 100 ms is test_panel_node's, in virtual time)
        ctl.wait_for(heartbeat_state(0x7F))
        _raw(ctl, 0x615, bytes([0x23, 0x16, 0x10, 0x01, 0xF4, 0x01, 0x01, 0x00]))  # C=1, 500 ms
        ctl.wait_for(_sdo_answer)
        ctl.send(Nmt(0x01, 0x15))
        ctl.wait_for(heartbeat_state(0x05))
        # the controller falls silent (no heartbeats): EMCY 0x8130, then pre-operational
        deadline = time.monotonic() + HANG_S
        emcy = None
        while emcy is None and time.monotonic() < deadline:
            m = ctl.bus.recv(0.05)
            if m is not None and m.arbitration_id == 0x095:
                emcy = bytes(m.data)
        assert emcy is not None and emcy[:2] == bytes([0x30, 0x81]) and len(emcy) == 8
        # beating again (Controller.wait_for beats): the error is reset, the node stays
        # pre-operational until started again
        _, _, reset = ctl.wait_for(lambda s: s[1] == 0x095)
        assert reset is not None and reset.code == 0  # type: ignore[attr-defined]
        ctl.wait_for(heartbeat_state(0x7F))
    finally:
        ctl.close()


def test_short_pdo_is_an_emcy_and_buttons_only_when_operational(hub: Any, spawn: Any) -> None:
    port = hub.info["port"]
    ctl = Controller(port)
    try:
        _sim(spawn, port)
        ctl.wait_for(heartbeat_state(0x7F))
        _raw(ctl, 0x000, bytes([0x01]))  # an NMT frame of DLC 1: not a command
        for _ in range(3):
            ctl.wait_for(heartbeat_state(0x7F))
        ctl.send(Nmt(0x01, 0x15))
        ctl.wait_for(heartbeat_state(0x05))
        _raw(ctl, 0x315, bytes([1, 0, 1, 1, 1]))  # display DLC 5 < 7: not processed
        _, _, emcy = ctl.wait_for(lambda s: s[1] == 0x095)
        assert emcy.code == 0x8210  # type: ignore[attr-defined]
        mark = len(ctl.seen)
        for _ in range(4):  # ~0.8 s: no work on a display not taken
            ctl.wait_for(heartbeat_state(0x05))
        assert not any(isinstance(s[2], Button) for s in ctl.seen[mark:])
        ctl.send(Display(1, 1, CellState.RUNNING, 1, 0))
        ctl.send(Nmt(0x80, 0x15))  # pre-operational before the 0.5 s of work are over
        ctl.wait_for(heartbeat_state(0x7F))
        mark = len(ctl.seen)
        for _ in range(6):
            ctl.wait_for(heartbeat_state(0x7F))
        assert not any(isinstance(s[2], Button) for s in ctl.seen[mark:])  # no TPDO now
        ctl.send(Nmt(0x01, 0x15))
        _, done = ctl.button(ButtonCommand.DONE, 1)  # the person finished meanwhile
        ctl.reply(done)
    finally:
        ctl.close()


def test_reboot_option_boots_again_and_forgets_the_display(hub: Any, spawn: Any) -> None:
    port = hub.info["port"]
    ctl = Controller(port)
    try:
        _sim(spawn, port, "--reboot-every", "1.0")
        ctl.wait_for(heartbeat_state(0x00))
        ctl.wait_for(heartbeat_state(0x7F))
        ctl.send(Nmt(0x01, 0x15))
        ctl.wait_for(heartbeat_state(0x05))
        t0, _, _ = ctl.wait_for(heartbeat_state(0x00), timeout=3)  # rebooted: boot-up
        t1, _, _ = ctl.wait_for(heartbeat_state(0x00), timeout=3)  # and again
        assert 0.8 < t1 - t0 < 1.6
        after = [s[2].state for s in ctl.seen if isinstance(s[2], Heartbeat)
                 and s[2].node == 0x15 and s[0] > t0]
        assert 0x05 not in after  # pre-operational after each boot, until started
    finally:
        ctl.close()
