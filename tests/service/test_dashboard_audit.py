"""Every Dashboard action is a journal record with its reply, shown by `cellctl report`
(issue 20, DESIGN §8): a robot whose program is stopped at start-up, a cell that allows
autoplay — the controller's `play` (and what it loaded) is in the journal and the report."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from cellrun import EXAMPLES, check_shift, finish, report, start_run  # noqa: E402
from wired import wired_cell_file  # noqa: E402

from cellctl.runtime.service.journal import read_journal  # noqa: E402
from cellctl.runtime.sim.buscell import simulators  # noqa: E402

SPEED = 20.0
pytestmark = pytest.mark.timeout(400)


def test_the_controllers_dashboard_actions_are_journaled_and_reported(tmp_path: Path) -> None:
    with simulators(EXAMPLES / "paper_cell.toml", None, SPEED, tmp_path,
                    robot_args=("--program-stopped", "--no-operator-play"),
                    local_mode=False) as ports:  # Remote Control: the controller plays
        journal = tmp_path / "journal.sqlite"
        cell = wired_cell_file(tmp_path / "cell.toml", ports, journal,
                               extra_robot='program = "cellctl.urp"\nautoplay = true\n')
        rc, out = finish(start_run(cell, SPEED, tmp_path / "run.log", "--json"))
        assert rc == 0, (tmp_path / "run.log").read_text()[-3000:]
    check_shift(json.loads(out), cell)
    _, recs = read_journal(journal)
    plays = [r for r in recs if r["kind"] == "robot_dashboard" and r["command"] == "play"]
    assert plays and plays[0]["ok"] and plays[0]["reply"].startswith("Starting program"), plays
    shown = report(journal)["shift"]["dashboard"]
    assert any(a["command"] == "play" and a["ok"] for a in shown), shown
