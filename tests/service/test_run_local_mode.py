"""`cellctl run` on a UR10e in Local mode with `autoplay = false` (the defaults, DESIGN §7.1):
the program is stopped at start and the person at the robot presses play on the pendant; the
arm enters reduced mode mid-task (a normal running state: nothing pauses) and later makes a
protective stop that the person clears and plays on. The shift completes, every program once.
Each part is its own process over loopback."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from cellrun import (  # noqa: E402
    EXAMPLES,
    check_no_program_twice,
    check_shift,
    finish,
    start_run,
)
from wired import wired_cell_file  # noqa: E402

from cellctl.runtime.service.journal import read_journal  # noqa: E402
from cellctl.runtime.sim.buscell import simulators  # noqa: E402

SPEED = 20.0
pytestmark = pytest.mark.timeout(600)

SCENARIO = """
seed = 3
[[events]]
job = "J1"
when = { at = 4.0 }
source = "robot"
message = "reduced"
clears = 8.0
[[events]]
job = "J1"
when = { at = 30.0 }
source = "robot"
message = "protective_stop"
clears = 2.0
"""


def test_a_shift_in_local_mode_with_autoplay_off(tmp_path: Path) -> None:
    scenario = tmp_path / "scenario.toml"
    scenario.write_text(SCENARIO, encoding="utf-8")
    robot_log = tmp_path / "robot-runs.jsonl"
    with simulators(EXAMPLES / "paper_cell.toml", scenario, SPEED, tmp_path,
                    robot_args=("--program-stopped", "--log", str(robot_log))) as ports:
        journal = tmp_path / "journal.sqlite"
        cell = wired_cell_file(tmp_path / "cell.toml", ports, journal)
        assert "autoplay" not in cell.read_text()  # the default: false
        rc, out = finish(start_run(cell, SPEED, tmp_path / "run.log", "--json"))
        assert rc == 0, (tmp_path / "run.log").read_text()[-3000:]
    result = json.loads(out)
    check_shift(result, cell)
    check_no_program_twice(robot_log, cell)
    assert "Dashboard refused" not in (tmp_path / "run.log").read_text()  # asked nothing
    runs = [json.loads(ln) for ln in robot_log.read_text().splitlines()]
    assert runs and all(r["status"] == "done" for r in runs), runs  # nothing cut or aborted
    _, recs = read_journal(journal)
    faults = [r for r in recs if r["kind"] == "robot_fault"]
    assert not [r for r in faults if "REDUCED" in r["reason"]]  # reduced mode pauses nothing
    assert [r for r in faults if r["fault"] == "protective_stop"]  # the stop did pause
