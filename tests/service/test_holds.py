"""The cell's holds (DESIGN §7.2, §8): a lost panel pauses the job at the next level boundary
— a job boundary too — and the job resumes when the panel is back; each pause is a record."""

from __future__ import annotations

from pathlib import Path

from cellctl.core.assignment.solve import solve_job
from cellctl.core.cellfile import load_cell
from cellctl.core.scheduler.dynamic import ScanInputs
from cellctl.core.scheduler.execution import Assign
from cellctl.runtime.service.record import to_record
from statecharts.cell import CellChart
from statecharts.commands import Directive, Held, Released

CELL = Path(__file__).resolve().parents[2] / "examples" / "paper_cell.toml"


def test_a_panel_lost_while_planning_holds_the_new_job_until_it_is_back() -> None:
    cell = load_cell(CELL)
    chart = CellChart(cell)
    chart.begin()
    chart.drain()
    chart.panel(online=False, reason="no heartbeat from panel node 0x15 for 1.0 s")
    chart.planned(plan=solve_job(cell, "J1"))
    out = chart.drain()
    assert chart.state == "job_paused"
    assert not [c for c in out if isinstance(c, Directive) and isinstance(c.action, Assign)]
    held = [c for c in out if isinstance(c, Held)]
    assert [h.why for h in held] == ["panel"] and "0x15" in held[0].reason
    assert to_record(held[0], 0)["kind"] == "hold"
    chart.scan(inputs=ScanInputs())
    assert not [c for c in chart.drain()
                if isinstance(c, Directive) and isinstance(c.action, Assign)]
    chart.panel(online=True)
    assert chart.state == "job_level"
    assert any(isinstance(c, Released) for c in chart.drain())
    chart.scan(inputs=ScanInputs())
    started = [c.action for c in chart.drain()
               if isinstance(c, Directive) and isinstance(c.action, Assign)]
    assert {a.agent.value for a in started} == {"human", "robot"}  # level 1 begins now


def test_a_stop_asked_for_every_scan_pauses_once_and_is_not_an_ignored_trigger_a_scan(
        ) -> None:
    """The service's stop holds the cell on every scan until the robot is safe (scan.py):
    the level pauses once, one Held record, and no `pause` is ignored while it stands."""
    cell = load_cell(CELL)
    chart = CellChart(cell)
    chart.begin()
    chart.drain()
    chart.planned(plan=solve_job(cell, "J1"))
    chart.scan(inputs=ScanInputs())
    chart.drain()
    assert chart.state == "job_level"
    out = []
    for _ in range(50):
        chart.hold_for_stop()
        chart.scan(inputs=ScanInputs())
        out += chart.drain()
    assert chart.state == "job_paused"
    assert [c.why for c in out if isinstance(c, Held)] == ["stop"]
    assert chart.ignored["pause"] == 0
