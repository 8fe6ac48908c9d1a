"""`cellctl study CELL --durations-from JOURNAL` (DESIGN §12) on a journal written by
`cellctl run` over the simulated buses, with a scenario whose human times are known: the
fitted means are within 5 % of them, and the study's shifts draw those times."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from cellrun import ROOT, finish, start_run  # noqa: E402
from wired import wired_cell_file  # noqa: E402

from cellctl.core.cellfile import parse_cell  # noqa: E402
from cellctl.runtime.sim.buscell import simulators  # noqa: E402
from cellctl.study.fits import fit_durations, journal_samples  # noqa: E402

SPEED = 5.0  # a person's lag at the panel is wall time: 5 s of wall per task keeps it small
H1 = 25.0  # the scenario's real human time (nominal 20)
pytestmark = pytest.mark.timeout(400)

CELL = f"""
[cell]
name = "fit-cell"
scan_period_ms = 10

[tasks.H1]
human = {{ cost = 0.4, time = 20 }}
robot = {{ able = false }}
[tasks.R1]
robot = {{ cost = 0.1, time = 10, program = 1 }}
human = {{ able = false }}

{"".join(f'[jobs.J{i}]{chr(10)}tasks = ["H1", "R1"]{chr(10)}' for i in range(1, 6))}
[shift]
jobs = ["J1", "J2", "J3", "J4", "J5"]
"""


def _study(cell: Path, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "cellctl", "study", str(cell), *args],
                          capture_output=True, text=True, timeout=300, cwd=ROOT)


def test_fits_from_a_run_journal_match_the_scenarios_human_times(tmp_path: Path) -> None:
    source = tmp_path / "fit_cell.toml"
    source.write_text(CELL, encoding="utf-8")
    scenario = tmp_path / "scenario.toml"
    scenario.write_text(f"seed = 1\n[human.durations]\nH1 = {H1}\n", encoding="utf-8")
    journal = tmp_path / "journal.sqlite"
    with simulators(source, scenario, SPEED, tmp_path) as ports:
        cell = wired_cell_file(tmp_path / "cell.toml", ports, journal, source=source)
        rc, _ = finish(start_run(cell, SPEED, tmp_path / "run.log"))
        assert rc == 0, (tmp_path / "run.log").read_text()[-3000:]
    r = _study(cell, "--durations-from", str(journal), "--cells", "cell", "--family",
               "spread", "--shifts", "1", "--policies", "off", "--jobs", "1", "--json",
               "--out", str(tmp_path / "study"))
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    fits = {(f["task"], f["agent"]): f for f in out["durations"]["fits"]}
    assert set(fits) == {("H1", "human"), ("R1", "robot")}
    f = fits[("H1", "human")]
    assert f["n"] == 5 and abs(f["mean"] - H1) <= 0.05 * H1, f
    # the robot's times carry the Modbus handshake and the machine's load (only the lower
    # bound is the scenario's: nominal 10 s)
    assert fits[("R1", "robot")]["mean"] >= 10.0
    assert (tmp_path / "study" / "study_fits.png").is_file()
    (line,) = (tmp_path / "study" / "shifts.jsonl").read_text().splitlines()
    drawn = json.loads(line)["scenario"]["human"]["durations"]
    # a draw from the fit: within three of its sigmas of its log-mean (the samples' spread is
    # the panel's wall-clock lag at SPEED, larger on a loaded machine), and the fit is tight
    assert f["sigma"] <= 0.25, f
    assert abs(math.log(drawn["H1"]) - f["mu"]) <= 3 * f["sigma"] + 1e-3, (drawn, f)
    # a journal of another cell is skipped with a note; with no fit the nominal model stays
    other = parse_cell(tomllib.loads(CELL.replace("fit-cell", "other-cell")))
    samples, notes = journal_samples(other, [journal])
    assert samples == {} and any("another cell" in n for n in notes)
    fitted, left = fit_durations(other, samples)
    assert fitted == [] and sum("no done sample" in n for n in left) == 2


def test_a_missing_journal_is_a_clear_error(tmp_path: Path) -> None:
    cell = ROOT / "examples" / "paper_cell.toml"
    r = _study(cell, "--durations-from", str(tmp_path / "none.sqlite"), "--json")
    assert r.returncode == 2 and "no such journal" in json.loads(r.stdout)["error"]
