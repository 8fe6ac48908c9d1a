"""The shared drawing code on hand-made shifts: what counts as moved, where levels begin, every
outcome drawn — and `cellctl report JOURNAL --out` writing the same report as `sim --report`."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from cellctl.core.cellfile import load_cell
from cellctl.report.gantt import draw_job, level_starts, moved, planned_at
from cellctl.report.quality import points
from cellctl.runtime.service.journal import Journal

from .report_html import ReportPage, close

ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "examples" / "paper_cell.toml"
CELL = load_cell(PAPER)
PNG = b"\x89PNG\r\n\x1a\n"
PLAN = {"job": "J2", "status": "optimal", "cycle_time": 65.0, "solver": "cbc",
        "solve_time_s": 0.01, "levels": [
            {"cycle_time": 15.0, "human": ["T3"], "robot": ["T4"]},
            {"cycle_time": 50.0, "human": ["T1", "T2"], "robot": ["T5", "T6"]}]}


def _e(task: str, agent: str, level: int, start: float, end: float, outcome: str = "done"
       ) -> dict:
    return {"task": task, "agent": agent, "level": level, "start": start, "end": end,
            "outcome": outcome}


def test_moved_names_the_plans_level_or_agent() -> None:
    where = planned_at(PLAN)
    assert where == {"T3": ("human", 1), "T4": ("robot", 1), "T1": ("human", 2),
                     "T2": ("human", 2), "T5": ("robot", 2), "T6": ("robot", 2)}
    assert moved(_e("T5", "robot", 1, 13, 38), where) == "from L2"  # pulled forward
    assert moved(_e("T1", "robot", 2, 20, 32), where) == "from human"  # delegated
    assert moved(_e("T4", "robot", 1, 0, 12), where) is None
    assert moved(_e("home", "robot", 1, 12, 17, "home"), where) is None
    assert moved(_e("pause", "human", 2, 60, 65, "pause"), where) is None


def test_levels_begin_at_their_first_task() -> None:
    timeline = [_e("T3", "human", 1, 0, 16), _e("T4", "robot", 1, 0.5, 12),
                _e("home", "robot", 2, 12, 17, "home"), _e("T1", "human", 2, 16, 31),
                _e("T5", "robot", 2, 17, 42)]
    assert level_starts(timeline) == {1: 0.0, 2: 16.0}


def test_every_outcome_and_message_is_drawn(tmp_path: Path) -> None:
    job = {"job": "J2", "plan": PLAN, "makespan": 70.0, "fault": "robot fault: test",
           "timeline": [_e("T3", "human", 1, 0, 16), _e("T4", "robot", 1, 0, 5, "failed"),
                        _e("home", "robot", 1, 5, 10, "home"), _e("T1", "human", 2, 16, 16,
                                                                  "aborted"),
                        _e("T1", "robot", 2, 16, 28), _e("T2", "human", 2, 16, 31),
                        _e("T5", "robot", 2, 28, 53), _e("pause", "human", 2, 31, 65,
                                                         "pause")],
           "messages": [{"time": 16.0, "source": "human", "message": "delegate", "task": "T1",
                         "result": "accepted", "reason": ""},
                        {"time": 40.0, "source": "human", "message": "reassign", "task": "T5",
                         "result": "refused", "reason": "running"}]}
    path = draw_job(job, CELL, tmp_path / "g.png")
    assert path.read_bytes()[:8] == PNG


def test_quality_points_are_at_each_jobs_end() -> None:
    result = {"jobs": [{"job": "J1", "makespan": 90.0, "metrics": {"weight": 1.0}},
                       {"job": "J2", "makespan": 60.0, "metrics": {"weight": 0.9}}]}
    assert points(result, "weight") == ([90.0, 150.0], [1.0, 0.9], ["J1", "J2"])


@pytest.fixture(scope="module")
def simulated() -> dict:
    r = subprocess.run([sys.executable, "-m", "cellctl", "sim", str(PAPER), "--scenario",
                        str(ROOT / "examples" / "scenarios" / "delegate_reassign.toml"),
                        "--json"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    return json.loads(r.stdout)


def test_report_out_draws_a_journalled_shift(simulated: dict, tmp_path: Path) -> None:
    """The shift written into a journal record by record (as `cellctl run` does), then
    `cellctl report --out`: its page shows the journal's numbers."""
    path = tmp_path / "journal.sqlite"
    j = Journal.open(path, CELL)
    j.new_shift()
    j.add({"kind": "shift_started", "t": 0.0, "cell": CELL.name, "speed": 1.0,
           "cell_path": str(PAPER)})
    t0 = 0.0
    for pos, job in enumerate(simulated["jobs"]):
        j.add({"kind": "job_started", "t": t0, "job": job["job"], "position": pos,
               "plan": job["plan"]})
        events = []
        for e in job["timeline"]:
            events.append((t0 + e["start"], 1, {"kind": "task_started", "t": t0 + e["start"],
                                                 "agent": e["agent"], "task": e["task"],
                                                 "level": e["level"]}))
            events.append((t0 + e["end"], 0, {"kind": "task_ended", "t": t0 + e["end"],
                                               "agent": e["agent"], "task": e["task"],
                                               "outcome": e["outcome"], "level": e["level"]}))
        for _, _, rec in sorted(events, key=lambda x: (x[0], x[1])):
            j.add(rec)
        t0 += job["makespan"]
        state = {n: [v, 0.0, t0] for n, v in job["metrics"].items()}
        j.add({"kind": "job_ended", "t": t0, "job": job["job"], "metrics": job["metrics"],
               "state": state})
    j.add({"kind": "shift_ended", "t": t0, "state": state})
    j.commit()
    j.close()
    out = tmp_path / "rep"
    r = subprocess.run([sys.executable, "-m", "cellctl", "report", str(path), "--out", str(out),
                        "--json"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    page = ReportPage((out / "index.html").read_text())
    assert sorted(page.images) == ["gantt_J1.png", "gantt_J2.png", "job_quality.png"]
    rows = page.tables[0][1:]
    for row, job in zip(rows, simulated["jobs"], strict=True):
        assert row[1] == job["job"] and close(row[3], job["makespan"])
        assert close(row[5], job["idle"]["robot"])
