"""The OPC UA address space of a cell (DESIGN §6): the nodes, and each snapshot written to them.

Namespace `urn:cellctl:CELLNAME`; under Objects one `Cell` node holding the Machinery building
blocks by browse name (OPC 40001-1: `Identification`, `MachineryItemState`, `OperationMode`)
and the cell itself: the shift, the job and its plan, each agent, the panel, the job quality,
the counters, and the plant's methods. `flat(snapshot)` is the one mapping from a snapshot to
node values; the server writes only the values that changed, with the scan's wall time as
source timestamp.
"""

from __future__ import annotations

import json
from typing import Any

from asyncua import Server, ua

from cellctl.core.model import Cell
from cellctl.runtime.faces.cell_snapshot import CellSnapshot

S, D, I32, U32, B = (ua.VariantType.String, ua.VariantType.Double, ua.VariantType.Int32,
                     ua.VariantType.UInt32, ua.VariantType.Boolean)
# (folder, variable, type, initial, unit/meaning) — the node table of systemd/README.md
NODES: list[tuple[str, str, ua.VariantType, Any]] = [
    ("MachineryItemState", "CurrentState", S, "NotAvailable"),
    ("OperationMode", "CurrentState", S, "None"),
    ("Shift", "Jobs", S, []),
    ("Shift", "Position", U32, 0),
    ("Shift", "Complete", B, False),
    ("Job", "Name", S, ""),
    ("Job", "Level", U32, 0),
    ("Job", "CycleTime", D, 0.0),
    ("Job", "CellTime", D, 0.0),
    ("Job", "State", S, "idle"),
    ("Job", "Reason", S, ""),
    ("Job", "Plan", S, "[]"),
    ("Job", "SolveTime", D, 0.0),
    ("Job", "Gap", D, 0.0),
    ("Job", "Held", S, ""),
    ("Human", "Task", S, ""), ("Human", "Status", S, ""),
    ("Human", "Progress", D, 0.0), ("Human", "Remaining", D, 0.0),
    ("Robot", "Task", S, ""), ("Robot", "Status", S, ""),
    ("Robot", "Progress", D, 0.0), ("Robot", "Remaining", D, 0.0),
    ("Robot", "FaultReason", S, ""),
    ("Panel", "Online", B, True), ("Panel", "Reason", S, ""),
    ("Counters", "JobsDone", U32, 0), ("Counters", "TasksDone", U32, 0),
    ("Counters", "MessagesAccepted", U32, 0), ("Counters", "MessagesRefused", U32, 0),
    ("Counters", "Faults", U32, 0),
    ("Counters", "HumanIdleTime", D, 0.0), ("Counters", "RobotIdleTime", D, 0.0),
]


def operation_mode(snap: CellSnapshot) -> str:
    """OPC 40001-1 MachineryOperationMode: Processing while a shift runs, else None."""
    running = snap.job != "" and not snap.shift_complete and snap.display != "fault"
    return "Processing" if running else "None"


def flat(snap: CellSnapshot) -> dict[tuple[str, str], Any]:
    """Every variable's value in this snapshot, keyed by (folder, name)."""
    out: dict[tuple[str, str], Any] = {
        ("MachineryItemState", "CurrentState"): snap.state,
        ("OperationMode", "CurrentState"): operation_mode(snap),
        ("Shift", "Jobs"): list(snap.jobs), ("Shift", "Position"): snap.position,
        ("Shift", "Complete"): snap.shift_complete,
        ("Job", "Name"): snap.job, ("Job", "Level"): snap.level,
        ("Job", "CycleTime"): snap.cycle_time, ("Job", "CellTime"): round(snap.cell_time, 3),
        ("Job", "State"): snap.display, ("Job", "Reason"): snap.reason,
        ("Job", "Plan"): json.dumps([{"human": list(h), "robot": list(r)}
                                     for h, r in snap.plan_levels]),
        ("Job", "SolveTime"): snap.solve_time_s, ("Job", "Gap"): snap.gap,
        ("Job", "Held"): snap.held,
        ("Robot", "FaultReason"): snap.robot_reason,
        ("Panel", "Online"): snap.panel_ok, ("Panel", "Reason"): snap.panel_reason,
        ("Counters", "JobsDone"): snap.counters.jobs_done,
        ("Counters", "TasksDone"): snap.counters.tasks_done,
        ("Counters", "MessagesAccepted"): snap.counters.messages_accepted,
        ("Counters", "MessagesRefused"): snap.counters.messages_refused,
        ("Counters", "Faults"): snap.counters.faults,
        ("Counters", "HumanIdleTime"): round(snap.counters.human_idle_s, 3),
        ("Counters", "RobotIdleTime"): round(snap.counters.robot_idle_s, 3),
    }
    for folder, a in (("Human", snap.human), ("Robot", snap.robot)):
        out[(folder, "Task")] = a.task
        out[(folder, "Status")] = a.status
        out[(folder, "Progress")] = round(a.progress, 4)
        out[(folder, "Remaining")] = round(a.remaining, 3)
    for m in snap.metrics:
        out[("JobQuality", m.name)] = m.value
    return out


class CellSpace:
    """The nodes of one cell on a server (built once, before the server starts)."""

    def __init__(self) -> None:
        self.vars: dict[tuple[str, str], tuple[ua.NodeId, ua.VariantType]] = {}
        self.cell_node: Any = None
        self.idx = 0

    async def build(self, server: Server, cell: Cell, digest: str, version: str,
                    methods: dict[str, Any]) -> None:
        idx = self.idx = await server.register_namespace(f"urn:cellctl:{cell.name}")
        root = self.cell_node = await server.nodes.objects.add_object(idx, "Cell")
        await root.set_event_notifier([ua.EventNotifier.SubscribeToEvents])
        ident = await root.add_object(idx, "Identification")
        for name, value in (("Name", cell.name), ("SoftwareRevision", version),
                            ("CellFileDigest", digest), ("Manufacturer", "cellctl")):
            await ident.add_property(idx, name, ua.Variant(value, S))
        folders: dict[str, Any] = {}
        for folder, name, vtype, initial in NODES:
            if folder not in folders:
                folders[folder] = await root.add_object(idx, folder)
            await self._var(folders[folder], folder, name, vtype, initial)
        jq = await root.add_object(idx, "JobQuality")
        for m in cell.metrics:
            node = await self._var(jq, "JobQuality", m.name, D, 0.0)
            await node.add_property(idx, "Bound", ua.Variant(float(m.bound), D))
            await node.add_property(idx, "Kind", ua.Variant(m.kind, S))
        strings = ua.Argument(Name="jobs", DataType=ua.NodeId(ua.ObjectIds.String),
                              ValueRank=1, ArrayDimensions=[0],
                              Description=ua.LocalizedText("job names of the cell file"))
        reason = ua.Argument(Name="reason", DataType=ua.NodeId(ua.ObjectIds.String),
                             ValueRank=-1, ArrayDimensions=[],
                             Description=ua.LocalizedText("why the cell holds"))
        result = ua.Argument(Name="result", DataType=ua.NodeId(ua.ObjectIds.String),
                             ValueRank=-1, ArrayDimensions=[],
                             Description=ua.LocalizedText("what was done, or why not"))
        for name, args in (("EnqueueJobs", [strings]), ("StartShift", [strings]),
                           ("Hold", [reason]), ("Release", [])):
            await root.add_method(idx, name, methods[name], args, [result])

    async def _var(self, parent: Any, folder: str, name: str, vtype: ua.VariantType,
                   initial: Any) -> Any:
        node = await parent.add_variable(self.idx, name, ua.Variant(initial, vtype))
        self.vars[(folder, name)] = (node.nodeid, vtype)
        return node
