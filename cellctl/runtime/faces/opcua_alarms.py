"""The cell's faults as OPC UA alarms (OPC 10000-9 Alarms & Conditions, AlarmConditionType).

A SCADA's alarm list wants conditions, not only events: each fault the plant must see is one
condition object under `Cell/Alarms` — `CellFault` (the cell faulted, or its journal cannot
be written), `RobotFault` (the robot is not ready, and why), `PanelLost` (the panel's
heartbeat) — and its state follows the snapshots the scan publishes: active with the reason
as `Message` while the snapshot says so, inactive once it no longer does. Each change is an
AlarmConditionType event from the `Cell` node (ActiveState, AckedState, Retain, Severity,
ConditionName, the condition's NodeId), so a client subscribed to the cell's events sees it;
ConditionRefresh replays the retained ones. An operator acknowledges with the standard
`Acknowledge(EventId, Comment)` of AcknowledgeableConditionType on the condition; an alarm
stays retained until it is both inactive and acknowledged. Acknowledging is the plant's
bookkeeping (it changes nothing in the cell): logged with the caller, not journaled.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import UTC, datetime
from typing import Any

from asyncua import Server, ua

from cellctl import logs
from cellctl.runtime.faces.cell_snapshot import CellSnapshot
from cellctl.runtime.faces.opcua_users import caller

_log = logs.get_logger("cellctl.runtime.faces.opcua_alarms")


def _cell(s: CellSnapshot) -> str:
    return (s.reason or "fault") if s.display == "fault" else ""


def _robot(s: CellSnapshot) -> str:
    return s.robot_reason


def _panel(s: CellSnapshot) -> str:
    return "" if s.panel_ok else (s.panel_reason or "panel heartbeat lost")


# (condition name, severity, the reason in a snapshot: "" when not active)
ALARMS: tuple[tuple[str, int, Callable[[CellSnapshot], str]], ...] = (
    ("CellFault", 800, _cell), ("RobotFault", 700, _robot), ("PanelLost", 600, _panel))


@dataclass
class _Condition:
    name: str
    severity: int
    reason_of: Callable[[CellSnapshot], str]
    gen: Any = None  # its event generator (the event object keeps the condition's fields)
    node: Any = None
    active: bool = False
    acked: bool = True
    reason: str = ""
    events: set[bytes] = field(default_factory=set)  # EventIds since it was last raised


class CellAlarms:
    """The alarm conditions of one cell on a server (built before the server starts)."""

    def __init__(self) -> None:
        self.conditions: dict[str, _Condition] = {
            n: _Condition(n, sev, f) for n, sev, f in ALARMS}
        self.triggered = 0

    async def build(self, server: Server, idx: int, cell_node: Any) -> None:
        folder = await cell_node.add_object(idx, "Alarms")
        for c in self.conditions.values():
            c.node = await folder.add_object(idx, c.name)
            c.gen = await server.get_event_generator(ua.ObjectIds.AlarmConditionType,
                                                     cell_node)
            ev = c.gen.event
            ev.SourceNode, ev.SourceName = c.node.nodeid, c.name
            ev.NodeId = c.node.nodeid  # the ConditionId: Acknowledge's object, the retain key
            ev.ConditionName, ev.BranchId = c.name, ua.NodeId(0)
            ev.Severity = c.severity
        server.link_method(server.get_node(ua.ObjectIds.AcknowledgeableConditionType_Acknowledge),
                           self.acknowledge)

    async def update(self, snap: CellSnapshot) -> None:
        """Follow one snapshot: an event for each condition whose state or reason changed."""
        if snap.seq <= 0:
            return  # nothing published yet: the start-up checks are not the cell's faults
        stamp = datetime.fromtimestamp(snap.wall, UTC) if snap.wall else None
        for c in self.conditions.values():
            reason = c.reason_of(snap)
            if bool(reason) == c.active and (not reason or reason == c.reason):
                continue
            if reason and not c.active:
                c.acked = False  # a new alarm waits for an operator's acknowledgement
                c.events.clear()
            c.active, c.reason = bool(reason), reason or c.reason
            await self._trigger(c, stamp)

    async def acknowledge(self, parent: ua.NodeId, event_id: ua.Variant,
                          comment: ua.Variant) -> ua.StatusCode:
        """AcknowledgeableConditionType.Acknowledge on one of our conditions."""
        c = next((c for c in self.conditions.values() if c.node.nodeid == parent), None)
        if c is None:
            return ua.StatusCode(ua.StatusCodes.BadNodeIdUnknown)
        eid = getattr(event_id, "Value", event_id)
        if eid not in c.events:  # not a notification of this alarm's occurrence
            return ua.StatusCode(ua.StatusCodes.BadEventIdUnknown)
        if c.acked:
            return ua.StatusCode(ua.StatusCodes.BadConditionBranchAlreadyAcked)
        c.acked = True
        text = getattr(getattr(comment, "Value", comment), "Text", None) or ""
        _log.info("opcua alarm acknowledged", alarm=c.name, user=caller.get() or "anonymous",
                  comment=text, job=None, level=None, task=None, agent=None)
        await self._trigger(c, None, comment=text)
        return ua.StatusCode(ua.StatusCodes.Good)

    async def _trigger(self, c: _Condition, stamp: datetime | None, comment: str = "") -> None:
        ev = c.gen.event
        ev.Message = ua.LocalizedText(c.reason if c.active else f"cleared: {c.reason}")
        ev.ActiveState = ua.LocalizedText("Active" if c.active else "Inactive", "en")
        setattr(ev, "ActiveState/Id", c.active)
        ev.AckedState = ua.LocalizedText("Acknowledged" if c.acked else "Unacknowledged", "en")
        setattr(ev, "AckedState/Id", c.acked)
        ev.Retain = c.active or not c.acked
        if comment:
            ev.Comment = ua.LocalizedText(comment)
        await c.gen.trigger(stamp)
        c.events.add(ev.EventId.Value if isinstance(ev.EventId, ua.Variant) else ev.EventId)
        self.triggered += 1
