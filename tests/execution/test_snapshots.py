"""The scan's snapshots (DESIGN §8, §11): each scan's frozen input image, its output image,
the charts' states and why each agent waits — kept for the last scans, JSON for the journal."""

from __future__ import annotations

import json

from cellctl.runtime.ports.events import EmergencyStop
from cellctl.runtime.scan.clock import VirtualClock
from cellctl.runtime.scan.image import snapshot_json
from cellctl.runtime.scan.loop import ScanRunner
from cellctl.runtime.sim.simulate import fixed_planner
from cellctl.runtime.sim.world import SimWorld
from cellctl.runtime.sim.wrist import sim_monitor

ESTOP_AT_3 = {"events": [{"job": "J1", "when": {"at": 3.0}, "source": "robot",
                          "message": "emergency_stop"}]}


def test_snapshots_say_what_each_scan_saw_did_and_why_agents_wait(paper_cell, plan_of,
                                                                  scenario_of) -> None:
    plan = plan_of(paper_cell, "J1", [["T5", "T7", "T8"], ["T9"]],
                   [["T3", "T4", "T6"], ["T1", "T2"]])
    world = SimWorld(paper_cell, scenario_of(ESTOP_AT_3))
    runner = ScanRunner(paper_cell, world, VirtualClock(), fixed_planner({"J1": plan}),
                        sim_monitor(paper_cell, world))
    runner.run()
    snaps = list(runner.snapshots)
    assert snaps and len(snaps) <= 200
    times = [s.inputs.time for s in snaps]
    assert times == sorted(times) and all(s.outputs.time == s.inputs.time for s in snaps)
    # the stop reached the scan as an input event, and the robot's task was cut by it
    stop = next(s for s in snaps if any(isinstance(e, EmergencyStop) for e in s.inputs.events))
    assert stop.inputs.time >= 3.0
    assert stop.states["robot"] == "estop"
    # the stop never clears: the stall faults the cell; the last scan says why agents wait
    last = snaps[-1]
    assert last.states["cell"] == "fault" and last.outputs.display == "fault"
    assert last.waiting["human"].startswith("fault: stalled")
    # the first scan shows the level's work handed out: the display and the robot's execute
    first = snaps[0]
    kinds = {type(c).__name__ for c in first.outputs.commands}
    assert {"ShowTask", "RobotCommand"} <= kinds
    json.dumps([snapshot_json(s) for s in snaps])  # the journal's form
