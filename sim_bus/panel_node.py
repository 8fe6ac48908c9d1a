"""The simulated panel as a CiA 301 node (DESIGN §7.2), as strict as a stock CANopen I/O panel.

Built on `canopen`'s LocalNode: its object dictionary (0x1000, 0x1001, 0x1016 consumer
heartbeat, 0x1017 producer heartbeat, 0x1018 identity) with canopen's SDO server, its NMT
slave and EMCY producer. What a stock device does and canopen's slave does not, is done here:
a reset (node or communication) sends the boot-up message and enters pre-operational again;
an NMT frame shorter than 2 bytes, an SDO request shorter than 8 are ignored; a heartbeat is
produced at the period 0x1017 says (from `step`, as the node's own timer); a controller
heartbeat missing for the time 0x1016 says gives EMCY 0x8130 and pre-operational (the 0x1029
default); a PDO shorter than its mapping gives EMCY 0x8210 and is not processed; the display
and LEDs are taken, and button PDOs sent, only while operational. `reboot` power-cycles it.

It opens its own python-can bus and knows only the contracts (the DBC codec), so it cannot
share a bug with the controller's driver.
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from dataclasses import dataclass, field

import can
import canopen
from canopen.objectdictionary import ODRecord, ODVariable, datatypes

from cellctl.logs import get_logger
from drivers.panel_codec import (
    EMCY_PDO_LENGTH,
    HEARTBEAT_PERIOD_S,
    Button,
    ButtonCommand,
    Display,
    FrameError,
    Heartbeat,
    Leds,
    Nmt,
    NmtCommand,
    NodeState,
    PanelCodec,
    Reply,
    frame_length,
)
from drivers.panel_contract import key_of

log = get_logger("cellctl.sim_bus.panel", agent="human")

EMCY_HEARTBEAT = 0x8130  # CiA 301: life guard / heartbeat error
ERROR_REGISTER_COMMUNICATION = 0x11  # generic + communication (0x1001 bits 0 and 4)
SDO_LENGTH = 8
DEVICE_TYPE = 0x000F0191  # CiA 401 I/O device, digital in + out
_STATE_OF = {NmtCommand.START: NodeState.OPERATIONAL, NmtCommand.STOP: NodeState.STOPPED,
             NmtCommand.PRE_OPERATIONAL: NodeState.PRE_OPERATIONAL}
_RESETS = (NmtCommand.RESET_NODE, NmtCommand.RESET_COMMUNICATION)
Send = Callable[[int, bytes], None]


def _var(name: str, index: int, sub: int, dtype: int, default: int, access: str = "rw"
         ) -> ODVariable:
    v = ODVariable(name, index, sub)
    v.data_type, v.default, v.access_type = dtype, default, access
    return v


def object_dictionary(node: int, heartbeat_ms: int) -> canopen.ObjectDictionary:
    """The panel's communication objects, with a stock device's defaults."""
    od = canopen.ObjectDictionary()
    od.add_object(_var("Device type", 0x1000, 0, datatypes.UNSIGNED32, DEVICE_TYPE, "ro"))
    od.add_object(_var("Error register", 0x1001, 0, datatypes.UNSIGNED8, 0, "ro"))
    consumer = ODRecord("Consumer heartbeat time", 0x1016)
    consumer.add_member(_var("Number of entries", 0x1016, 0, datatypes.UNSIGNED8, 1, "ro"))
    consumer.add_member(_var("Consumer heartbeat time 1", 0x1016, 1, datatypes.UNSIGNED32, 0))
    od.add_object(consumer)
    od.add_object(_var("Producer heartbeat time", 0x1017, 0, datatypes.UNSIGNED16,
                       heartbeat_ms))
    identity = ODRecord("Identity object", 0x1018)
    identity.add_member(_var("Number of entries", 0x1018, 0, datatypes.UNSIGNED8, 1, "ro"))
    identity.add_member(_var("Vendor-ID", 0x1018, 1, datatypes.UNSIGNED32, 0x0CE11C71, "ro"))
    od.add_object(identity)
    od.node_id = node
    return od


@dataclass
class _Periodic:
    """canopen's periodic task, run from the node's step instead of a python-can thread (so
    a reopened bus needs no new task, and heartbeats follow the node's clock)."""

    network: _NodeNetwork
    can_id: int
    data: bytes
    period: float
    due: float = 0.0

    def stop(self) -> None:
        if self in self.network.periodic:
            self.network.periodic.remove(self)

    def update(self, data: bytes) -> None:
        self.data = bytes(data)


class _NodeNetwork(canopen.Network):
    """A canopen Network whose sends go to the node's bus (or nowhere while it is down)."""

    def __init__(self, send: Send) -> None:
        super().__init__()
        self.sink = send
        self.periodic: list[_Periodic] = []

    def send_message(self, can_id: int, data: bytes, remote: bool = False) -> None:
        self.sink(can_id, bytes(data))

    def send_periodic(self, can_id: int, data: bytes, period: float,
                      remote: bool = False) -> _Periodic:  # type: ignore[override]
        task = _Periodic(self, can_id, bytes(data or b""), period)
        self.periodic.append(task)
        return task


@dataclass
class NodeLog:
    nmt: list[int] = field(default_factory=list)  # every NMT command for this node
    nmt_starts: int = 0
    boot_ups: int = 0
    emcy: list[int] = field(default_factory=list)  # EMCY codes sent
    malformed: int = 0
    pdo_ignored: int = 0  # RPDOs while not operational


class PanelNode:
    """Node P: feed it frames with `receive`, let it act with `step(now)`."""

    def __init__(self, codec: PanelCodec, send: Send, heartbeat_ms: int = round(
            HEARTBEAT_PERIOD_S * 1000)) -> None:
        self.codec = codec
        self.network = _NodeNetwork(send)
        self.node = canopen.LocalNode(codec.node, object_dictionary(codec.node, heartbeat_ms))
        self.network.add_node(self.node)
        self.log = NodeLog()
        self.display: Display | None = None  # None: nothing shown since (re)boot
        self.leds = Leds()
        self.replies: list[Reply] = []
        self.seq = 0  # the next button frame's sequence number (b3, rolling)
        self._ctrl_seen: float | None = None
        self._ctrl_missing = False
        self._booted = False

    @property
    def state(self) -> int:
        return int(self.node.nmt._state)  # canopen keeps it; it offers only the name

    @property
    def operational(self) -> bool:
        return self.state == NodeState.OPERATIONAL

    def boot(self, now: float) -> None:
        """Power-on (or reset): the boot-up message, then pre-operational and heartbeats."""
        self._booted = True
        self.log.boot_ups += 1
        for t in list(self.network.periodic):
            t.stop()
        self.node.nmt._state = int(NodeState.PRE_OPERATIONAL)  # so the reset is a change
        self.node.nmt.send_command(NmtCommand.RESET_NODE)  # state 0: sends the boot-up
        self.node.nmt.send_command(NmtCommand.PRE_OPERATIONAL)  # 0 -> 0x7F: heartbeat on
        for t in self.network.periodic:
            t.due = now + t.period
        self._ctrl_seen, self._ctrl_missing = None, False
        log.info("panel node booted", node=self.codec.node)

    def reboot(self, now: float) -> None:
        """A power cycle: RAM lost (display, LEDs, SDO-written settings), then boot-up."""
        self.node.data_store.clear()
        self.display, self.leds = None, Leds()
        self.boot(now)

    def send_button(self, b: Button) -> bool:
        """TPDO1, only while operational (a key pressed otherwise does nothing)."""
        if not self.operational:
            return False
        self.network.send_message(*self.codec.encode(b))
        return True

    def press(self, command: ButtonCommand, task: int) -> Button:
        """A key pressed: the button frame with the next rolling sequence number and the
        command's key, sent while operational (the number is used up either way)."""
        b = Button(int(command), task, self.seq, key_of(command))
        self.seq = (self.seq + 1) & 0xFF
        self.send_button(b)
        return b

    # --- frames in --------------------------------------------------------------------------
    def receive(self, msg: can.Message, now: float) -> None:
        if msg.is_extended_id or msg.is_error_frame or msg.is_remote_frame:
            return
        arb, data = msg.arbitration_id, bytes(msg.data)
        if arb == self.codec.sdo_request_id:
            if self.state == NodeState.STOPPED:  # CiA 301: stopped, a node takes NMT only
                return
            if len(data) < SDO_LENGTH:
                self.log.malformed += 1
                return
            self.network.notify(arb, data[:SDO_LENGTH], now)  # canopen's SDO server
            return
        try:
            frame = self.codec.decode(arb, data)
        except FrameError as e:
            self._malformed(e)
            return
        if isinstance(frame, Heartbeat) and frame.node == self.codec.controller:
            self._ctrl_seen = now
            if self._ctrl_missing:
                self._ctrl_missing = False
                self.node.emcy.reset()
                self.log.emcy.append(0)
        elif isinstance(frame, Nmt):
            self._nmt(frame.command, frame.node, now)
        elif isinstance(frame, Display | Leds | Reply):
            self._pdo(frame)

    def _malformed(self, e: FrameError) -> None:
        self.log.malformed += 1
        log.warning("malformed frame from the controller", reason=str(e))
        is_rpdo = e.frame_name in ("Display", "Leds", "Reply")
        if is_rpdo and e.kind == "bad_length" and self.operational:
            self._emcy(EMCY_PDO_LENGTH, struct.pack("<H", frame_length(e.frame_name)))

    def _pdo(self, frame: Display | Leds | Reply) -> None:
        if not self.operational:
            self.log.pdo_ignored += 1
            return
        if isinstance(frame, Display):
            self.display = frame
        elif isinstance(frame, Leds):
            self.leds = frame
        else:
            self.replies.append(frame)

    def _nmt(self, command: int, node: int, now: float) -> None:
        if node not in (0, self.codec.node):
            return
        self.log.nmt.append(command)
        if command == NmtCommand.START:
            self.log.nmt_starts += 1
        if command in _STATE_OF:
            self.node.nmt.send_command(command)  # canopen: the state, and the heartbeat's
        elif command == NmtCommand.RESET_NODE:
            self.reboot(now)  # application and communication parameters to their defaults
        elif command == NmtCommand.RESET_COMMUNICATION:
            for index in [i for i in self.node.data_store if 0x1000 <= i < 0x2000]:
                del self.node.data_store[index]
            self.boot(now)
        else:
            log.warning("unknown NMT command ignored", command=command)
            return
        log.info("NMT", command=command, state=NodeState(self.state).name)

    # --- the node's own timers --------------------------------------------------------------
    def step(self, now: float) -> None:
        """Heartbeat production (0x1017) and consumption (0x1016)."""
        if not self._booted:
            self.boot(now)
        period_ms = self._u("<H", 0x1017, 0)
        for t in list(self.network.periodic):
            if t.can_id == 0x700 + self.codec.node:
                t.period = period_ms / 1000.0
            if t.period > 0 and now >= t.due:  # on its grid; a late step restarts the grid
                t.due = t.due + t.period if now < t.due + t.period else now + t.period
                self.network.send_message(t.can_id, t.data)
        self._consume(now)

    def _consume(self, now: float) -> None:
        entry = self._u("<I", 0x1016, 1)
        node, time_ms = (entry >> 16) & 0x7F, entry & 0xFFFF
        if not node or not time_ms or node != self.codec.controller:
            return
        if self._ctrl_seen is None:
            self._ctrl_seen = now  # supervision starts with the first heartbeat expected
        if not self._ctrl_missing and now - self._ctrl_seen > time_ms / 1000.0:
            self._ctrl_missing = True
            log.warning("controller heartbeat missing", node=node, after_ms=time_ms)
            self._emcy(EMCY_HEARTBEAT, bytes([node]))
            if self.operational:  # 0x1029 default: operational -> pre-operational
                self.node.nmt.send_command(NmtCommand.PRE_OPERATIONAL)

    def _emcy(self, code: int, data: bytes) -> None:
        self.log.emcy.append(code)
        self.node.emcy.send(code, ERROR_REGISTER_COMMUNICATION, data)

    def _u(self, fmt: str, index: int, sub: int) -> int:
        return int(struct.unpack(fmt, self.node.get_data(index, sub))[0])
