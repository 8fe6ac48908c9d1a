"""Encode and decode the push-button panel's CAN frames (DESIGN §7.2) with the DBC in `drivers`.

The DBC (`panel.dbc`) is the one source of truth for the frames' ids, lengths and byte
positions (the PDO mappings); this module only adds what a DBC cannot say: the ids move with
the panel's node number, a frame shorter than its mapping is refused while extra bytes are
ignored (CiA 301), and some values are not allowed (an unknown button command, an unknown
heartbeat state). Both the controller's panel driver and the simulated panel use it, so a
frame means the same thing at both ends.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum
from functools import cache
from pathlib import Path

import cantools

DBC_PATH = Path(__file__).with_name("panel.dbc")
DBC_NODE = 0x15  # the panel node the DBC's ids are written for
CONTROLLER_NODE = 0x01
DUPLICATE_WINDOW_S = 2.0
HEARTBEAT_PERIOD_S = 0.2


class ButtonCommand(IntEnum):
    DONE = 1
    DELEGATE = 2
    REASSIGN = 3


class ReplyResult(IntEnum):
    ACCEPTED = 0
    UNKNOWN_TASK = 1
    AGENT_NOT_ABLE = 2
    NOT_ALLOWED_NOW = 3
    DUPLICATE = 4
    NO_ANSWER = 5  # the controller did not answer in time: try again, never a refusal (§12)


class NodeState(IntEnum):
    """CANopen NMT states as carried by a heartbeat."""

    BOOT = 0x00
    STOPPED = 0x04
    OPERATIONAL = 0x05
    PRE_OPERATIONAL = 0x7F


class CellState(IntEnum):
    IDLE = 0
    RUNNING = 1
    PAUSED = 2
    FAULT = 3
    PLANNING = 4
    REST = 5


class NmtCommand(IntEnum):
    """NMT command specifiers (byte 0 of id 0x000), as the DBC's NmtCommand values list them."""

    START = 0x01
    STOP = 0x02
    PRE_OPERATIONAL = 0x80
    RESET_NODE = 0x81
    RESET_COMMUNICATION = 0x82


NMT_START = NmtCommand.START
EMCY_RESET = 0x0000  # EMCY error code "error reset / no error"
EMCY_PDO_LENGTH = 0x8210  # CiA 301: PDO not processed due to length error


@dataclass(frozen=True)
class Nmt:
    command: int
    node: int


@dataclass(frozen=True)
class Heartbeat:
    node: int
    state: int


@dataclass(frozen=True)
class Emcy:
    code: int
    register: int
    data: bytes = bytes(5)


@dataclass(frozen=True)
class Button:
    command: int
    task: int
    seq: int
    key: int = 0


@dataclass(frozen=True)
class Reply:
    command: int
    task: int
    seq: int
    result: int


@dataclass(frozen=True)
class Display:
    task: int
    level: int = 0
    cell_state: int = CellState.IDLE
    job: int = 0
    robot_task: int = 0


def display_byte(n: int) -> int:
    """A level or job position for its one display byte (DESIGN §7.2 b2, b4: from 1): past
    255 it wraps to 1 again, so a long shift's display still changes from job to job instead
    of failing to encode; 0 (none) stays 0."""
    return 0 if n <= 0 else (n - 1) % 255 + 1


@dataclass(frozen=True)
class Leds:
    red: int = 0
    green: int = 0
    blue: int = 0
    blink: int = 0


Frame = Nmt | Heartbeat | Emcy | Button | Reply | Display | Leds


class FrameError(ValueError):
    """A frame with a known id but a bad length or value; `kind` names the counter to bump."""

    def __init__(self, kind: str, message: str, frame_name: str, data: bytes) -> None:
        super().__init__(f"{frame_name}: {message}")
        self.kind = kind
        self.frame_name = frame_name
        self.data = data


@cache
def database() -> cantools.database.can.Database:
    """The panel DBC, loaded once."""
    return cantools.database.load_file(str(DBC_PATH))  # type: ignore[return-value]


_SIGNALS: dict[str, tuple[type, tuple[str, ...]]] = {
    "NMT": (Nmt, ("NmtCommand", "NmtNode")),
    "Emcy": (Emcy, ("EmcyCode", "EmcyRegister", "EmcyData")),
    "Button": (Button, ("ButtonCommand", "ButtonTask", "ButtonSeq", "ButtonKey")),
    "Reply": (Reply, ("ReplyCommand", "ReplyTask", "ReplySeq", "ReplyResult")),
    "Display": (Display, ("DisplayTask", "DisplayLevel", "DisplayCellState", "DisplayJob",
                          "DisplayRobotTask")),
    "Leds": (Leds, ("LedRed", "LedGreen", "LedBlue", "LedBlink")),
}
_BY_TYPE = {cls: name for name, (cls, _) in _SIGNALS.items()}
_STATES = {int(s) for s in NodeState}
_PER_NODE = ("Emcy", "Button", "Reply", "Display", "Leds")  # ids that move with P
EMCY_DATA_BYTES = 5


def frame_length(name: str) -> int:
    """The DLC of a frame by its DBC name: the length of its PDO mapping."""
    return int(database().get_message_by_name(name).length)


class PanelCodec:
    """Frames of one panel node (P) and the controller (C = 0x01) to and from (id, bytes)."""

    def __init__(self, node: int = DBC_NODE, controller: int = CONTROLLER_NODE) -> None:
        if not 0 < node < 0x80 or not 0 < controller < 0x80 or node == controller:
            raise ValueError(f"bad CAN node ids: panel {node:#x}, controller {controller:#x}")
        self.node = node
        self.controller = controller
        db = database()
        self._id: dict[str, int] = {"NMT": db.get_message_by_name("NMT").frame_id}
        for name in _PER_NODE:
            self._id[name] = db.get_message_by_name(name).frame_id + node - DBC_NODE
        hb_base = db.get_message_by_name("PanelHeartbeat").frame_id - DBC_NODE
        self.panel_heartbeat_id = hb_base + node
        self.controller_heartbeat_id = hb_base + controller
        self.sdo_request_id = 0x600 + node  # SDO ids: canopen's own, not PDO mappings
        self.sdo_response_id = 0x580 + node
        self._name_of = {v: k for k, v in self._id.items()}

    def frame_id(self, name: str) -> int:
        """The arbitration id of a frame by its DBC name (NMT, Emcy, Button, Reply, …)."""
        if name == "PanelHeartbeat":
            return self.panel_heartbeat_id
        if name == "ControllerHeartbeat":
            return self.controller_heartbeat_id
        return self._id[name]

    def known(self, arbitration_id: int) -> bool:
        return arbitration_id in self._name_of or arbitration_id in (
            self.panel_heartbeat_id, self.controller_heartbeat_id)

    def encode(self, frame: Frame) -> tuple[int, bytes]:
        """(arbitration id, data of the DBC's length) for a frame."""
        if isinstance(frame, Heartbeat):
            name = "PanelHeartbeat" if frame.node == self.node else "ControllerHeartbeat"
            msg = database().get_message_by_name(name)
            data = msg.encode({msg.signals[0].name: frame.state & 0xFF}, strict=True)
            return 0x700 + frame.node, bytes(data)
        name = _BY_TYPE[type(frame)]
        cls, signals = _SIGNALS[name]
        raw = [getattr(frame, f) for f in _fields(cls)]
        values = {s: int.from_bytes(v, "little") if isinstance(v, bytes) else int(v)
                  for s, v in zip(signals, raw, strict=True)}
        data = database().get_message_by_name(name).encode(values, strict=True)
        return self._id[name], bytes(data)

    def decode(self, arbitration_id: int, data: bytes | bytearray) -> Frame | None:
        """The frame for (id, data); None for an id this panel does not use.

        Raises FrameError for a known id with a frame shorter than its mapping or a bad value.
        """
        data = bytes(data)
        if arbitration_id in (self.panel_heartbeat_id, self.controller_heartbeat_id):
            node = arbitration_id - 0x700
            name = "PanelHeartbeat" if node == self.node else "ControllerHeartbeat"
            self._check_length(name, data)
            if data[0] not in _STATES:
                raise FrameError("bad_value", f"unknown node state {data[0]:#x}", name, data)
            return Heartbeat(node=node, state=data[0])
        name = self._name_of.get(arbitration_id)
        if name is None:
            return None
        length = self._check_length(name, data)
        cls, signals = _SIGNALS[name]
        raw = database().get_message_by_name(name).decode(
            data[:length], decode_choices=False, scaling=False)
        if cls is Emcy:
            frame: Frame = Emcy(int(raw["EmcyCode"]), int(raw["EmcyRegister"]),
                                int(raw["EmcyData"]).to_bytes(EMCY_DATA_BYTES, "little"))
        else:
            frame = cls(*(int(raw[s]) for s in signals))
        self._check_values(name, frame, data)
        return frame

    @staticmethod
    def _check_length(name: str, data: bytes) -> int:
        length = frame_length(name)
        if len(data) < length:
            raise FrameError("bad_length", f"DLC {len(data)}, shorter than the mapping's "
                             f"{length}", name, data)
        return length

    @staticmethod
    def _check_values(name: str, frame: Frame, data: bytes) -> None:
        if isinstance(frame, Button) and frame.command not in tuple(ButtonCommand):
            raise FrameError("unknown_command", f"unknown command {frame.command}", name, data)
        # a Reply echoes whatever command the button frame carried, so only its result is checked
        if isinstance(frame, Reply) and frame.result not in tuple(ReplyResult):
            raise FrameError("bad_value", f"unknown result {frame.result}", name, data)
        if isinstance(frame, Display) and frame.cell_state not in tuple(CellState):
            raise FrameError("bad_value", f"unknown cell state {frame.cell_state}", name, data)


def _fields(cls: type) -> tuple[str, ...]:
    return tuple(cls.__dataclass_fields__)  # type: ignore[attr-defined]
