"""The typed ports (DESIGN §8): every input the scan sees is one of the crossing types (a
press is the core's `Message`, a robot status change its own frozen type, the panel's health
`PanelHealth`), the scan dispatches them by type, and a port that raises or hands over
garbage is a counted fault of that port — never a crashed scan."""

from __future__ import annotations

import dataclasses
from collections import deque
from collections.abc import Callable, Sequence
from typing import Any

import pytest

from cellctl.core.model import Agent
from cellctl.core.scheduler.execution import Message
from cellctl.runtime.ports.base import Health, Port
from cellctl.runtime.ports.events import (
    ROBOT_STATUS,
    EmergencyStop,
    PanelHealth,
    RobotCleared,
    RobotHomed,
)
from cellctl.runtime.scan.clock import VirtualClock
from cellctl.runtime.scan.inputs import INPUT_TYPES
from cellctl.runtime.scan.loop import ScanRunner
from cellctl.runtime.service.record import Recorder
from cellctl.runtime.sim.simulate import fixed_planner
from cellctl.runtime.sim.world import SimWorld
from cellctl.runtime.sim.wrist import sim_monitor
from statecharts.commands import Answered, RobotCommand, ShowTask

ESTOP_AT_3 = {"events": [
    {"job": "J1", "when": {"at": 3.0}, "source": "robot", "message": "emergency_stop",
     "clears": 5.0}]}
Inject = list[tuple[float, Callable[[float], list[Any]]]]


class Injecting(SimWorld):
    """The simulated cell, with extra inputs (or a failure) at given times."""

    def __init__(self, *a: Any, inject: Inject = (), raise_at: float | None = None,
                 bad_health_at: float | None = None) -> None:
        super().__init__(*a)
        self.inject = sorted(inject, key=lambda x: x[0])
        self.raise_at, self.bad_health_at = raise_at, bad_health_at
        self._t = 0.0

    def read(self, now: float) -> Sequence[Any]:
        self._t = now
        if self.raise_at is not None and now >= self.raise_at:
            self.raise_at = None  # once: nothing of the world is lost (it has not advanced)
            raise RuntimeError("port bug")
        out = list(super().read(now))
        while self.inject and self.inject[0][0] <= now + 1e-9:
            out += self.inject.pop(0)[1](now)
        return out

    def health(self) -> tuple[Health, Health]:
        if self.bad_health_at is not None and self._t >= self.bad_health_at:
            self.bad_health_at = None
            raise ValueError("health bug")
        return super().health()

    def next_event(self) -> float | None:
        times = [t for t in (super().next_event(), self.raise_at, self.bad_health_at,
                             self.inject[0][0] if self.inject else None) if t is not None]
        return min(times) if times else None


def _run(cell: Any, plan: Any, scenario: Any, spy: Callable[[ScanRunner], None] | None = None,
         **kw: Any) -> tuple[ScanRunner, dict[str, Any]]:
    cell = dataclasses.replace(cell, shift=("J1",))  # one job: its plan is given
    world = Injecting(cell, scenario, **kw)
    runner = ScanRunner(cell, world, VirtualClock(), fixed_planner({"J1": plan}),
                        sim_monitor(cell, world))
    runner.snapshots = deque(maxlen=None)  # every scan, not only the last ones
    rec = Recorder(cell)
    runner.trail.observers.append(rec.observe)
    if spy is not None:  # after each scan's inputs were taken
        runner.before_output.append(lambda now: spy(runner))
    runner.run()
    return runner, rec.result(runner.now)


@pytest.fixture
def j1(paper_cell: Any, plan_of: Any) -> Any:
    return plan_of(paper_cell, "J1", [["T7", "T8", "T5"], ["T9"]],
                   [["T3", "T4", "T6"], ["T1", "T2"]])


def test_every_input_and_output_is_one_of_the_crossing_types(paper_cell, j1, scenario_of):
    runner, result = _run(paper_cell, j1, scenario_of(ESTOP_AT_3))
    assert "fault" not in result["shift"]
    events = [e for s in runner.snapshots for e in s.inputs.events]
    assert events and all(isinstance(e, INPUT_TYPES) for e in events)
    presses = [e for e in events if isinstance(e, Message)]
    assert presses and all(p.source is Agent.HUMAN for p in presses)
    assert {p.task for p in presses if p.kind == "done"} == {"T7", "T8", "T5", "T9"}
    stops = [e for e in events if isinstance(e, EmergencyStop)]
    assert len(stops) == 1 and 3.0 <= stops[0].time < 3.1 and stops[0].task == "T3"
    assert any(isinstance(e, RobotCleared) and e.time >= 8.0 for e in events)
    for s in runner.snapshots:
        assert all(isinstance(c, RobotCommand | ShowTask) for c in s.outputs.commands)
        assert all(isinstance(r, Answered) for r in s.outputs.replies)


def test_dispatch_is_by_type_not_by_name(paper_cell, j1, scenario_of):
    """A robot status change reaches exactly its trigger (a `homed` while executing is
    ignored and counted as `homed`); a message from the robot's side is no press."""
    inject: Inject = [(5.0, lambda t: [RobotHomed(t)]),
                      (6.0, lambda t: [Message(Agent.ROBOT, "done", "T7", t)])]
    runner, result = _run(paper_cell, j1, scenario_of({}), inject=inject)
    plain, base = _run(paper_cell, j1, scenario_of({}))
    assert runner.robot.ignored["homed"] == plain.robot.ignored.get("homed", 0) + 1
    assert result == base  # the robot's "done" was not taken for the human's press


def test_garbage_from_a_port_is_dropped_and_counted(paper_cell, j1, scenario_of):
    inject: Inject = [(4.0, lambda t: ["press", {"kind": "press", "name": "done"}, None, 42])]
    runner, result = _run(paper_cell, j1, scenario_of({}), inject=inject)
    _, base = _run(paper_cell, j1, scenario_of({}))
    assert result == base
    assert runner.inputs.faults == {"garbage": 1}
    assert "4 input(s)" in (runner.inputs.last_fault or "")


def test_a_port_that_raises_never_crashes_the_scan(paper_cell, j1, scenario_of):
    runner, result = _run(paper_cell, j1, scenario_of({}), raise_at=10.0,
                          bad_health_at=20.0)
    assert "fault" not in result["shift"] and result["jobs"][0]["makespan"] > 0
    assert runner.inputs.faults == {"raised": 1, "health": 1}
    bad = [s for s in runner.snapshots if not s.inputs.robot.ready
           and "health raised ValueError" in (s.inputs.robot.reason or "")]
    assert len(bad) == 1 and not bad[0].inputs.panel.ready


def test_the_panel_health_is_a_typed_input_the_cell_chart_holds_on(paper_cell, j1,
                                                                   scenario_of):
    inject: Inject = [(2.0, lambda t: [PanelHealth(t, False, "cable cut")]),
                      (30.0, lambda t: [PanelHealth(t, True)])]
    seen: list[tuple[float, str | None]] = []
    runner, result = _run(paper_cell, j1, scenario_of({}), inject=inject,
                          spy=lambda r: seen.append((r.now, r.cellchart.panel_lost)))
    assert {why for t, why in seen if 2.0 <= t < 30.0} == {"cable cut"}
    assert {why for t, why in seen if t >= 30.0} == {None}
    assert "fault" not in result["shift"]


def test_a_port_declares_its_whole_face() -> None:
    class Half(Port[int, str]):
        def poll(self, now: float) -> tuple[int, ...]:
            return ()

    with pytest.raises(TypeError):
        Half()  # type: ignore[abstract]

    class Whole(Half):
        def apply(self, command: str) -> None:
            pass

    w = Whole()
    assert w.health() == Health() and w.next_event() is None and w.poll(0.0) == ()
    assert ROBOT_STATUS and all(t.__dataclass_params__.frozen for t in ROBOT_STATUS)
