"""The idle-time counters the plant reads (OPC UA `Counters/HumanIdleTime`, `RobotIdleTime`):
summed scan by scan on the scan thread, they agree with the report's per-job `idle` (makespan
less the agent's work in the timeline), which is computed from the task records afterwards —
on the paper's shift in virtual time, nominal and with the scenarios that slow the human and
make the robot fail."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from cellctl.core.cellfile import load_cell
from cellctl.core.scenario import NOMINAL, load_scenario
from cellctl.runtime.faces.cell_snapshot import SnapshotBoard
from cellctl.runtime.faces.publish import SnapshotPublisher
from cellctl.runtime.sim.simulate import simulate

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


@pytest.mark.parametrize("scenario", [None, "t5_slow.toml", "delegate_reassign.toml"])
def test_idle_counters_agree_with_the_report(scenario: str | None) -> None:
    cell = load_cell(EXAMPLES / "paper_cell.toml")
    scen = NOMINAL if scenario is None else load_scenario(EXAMPLES / "scenarios" / scenario,
                                                          cell)
    board = SnapshotBoard()
    pubs: list[Any] = []
    run = simulate(cell, scen, attach=lambda r: pubs.append(SnapshotPublisher(r, board)))
    jobs = run.result["jobs"]
    want = {a: sum(j["idle"][a] for j in jobs) for a in ("human", "robot")}
    got = board.latest.counters
    period = cell.scan_period_ms / 1000.0
    tol = period * (4 + 2 * sum(len(j["timeline"]) for j in jobs))  # a scan per edge
    assert want["human"] > 0 and want["robot"] > 0
    assert got.human_idle_s == pytest.approx(want["human"], abs=tol), (got, want)
    assert got.robot_idle_s == pytest.approx(want["robot"], abs=tol), (got, want)
