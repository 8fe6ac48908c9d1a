"""Scenario events that can never fire: refused at load time when the file says so, recorded in
the sim JSON (`unfired` on the job) when only the run can tell."""

from __future__ import annotations

import json

import pytest
from click.testing import CliRunner
from sim_json import check_sim_json

from cellctl.cli import cli
from cellctl.core.cellfile import load_cell
from cellctl.core.errors import ScenarioError
from cellctl.core.scenario import parse_scenario

PAPER_PLAN = ('[plans.J1]\nhuman = [["T7", "T8", "T5"], ["T9"]]\n'
              'robot = [["T3", "T4", "T6"], ["T1", "T2"]]\n')


def _event(job: str, when: str, message: str = "delegate", source: str = "human",
           task: str | None = "T5") -> str:
    t = f'task = "{task}"\n' if task else ""
    return (f'[[events]]\njob = "{job}"\nwhen = {when}\nsource = "{source}"\n'
            f'message = "{message}"\n{t}')


@pytest.fixture
def j1_only_cell(examples, tmp_path):
    text = (examples / "paper_cell.toml").read_text()
    assert 'jobs = ["J1", "J2"]' in text
    p = tmp_path / "j1_only.toml"
    p.write_text(text.replace('jobs = ["J1", "J2"]', 'jobs = ["J1"]'))
    return p


def test_an_event_for_a_job_not_in_the_shift_is_refused(j1_only_cell):
    cell = load_cell(j1_only_cell)
    with pytest.raises(ScenarioError) as e:
        parse_scenario({"events": [{"job": "J2", "when": {"at": 1.0}, "source": "human",
                                    "message": "delegate", "task": "T5"}]}, cell)
    (p,) = e.value.problems
    assert p.key == "events[0].job" and "not in the shift" in p.message


def test_cli_exits_2_naming_the_file_and_key_for_a_job_not_in_the_shift(j1_only_cell, tmp_path):
    sc = tmp_path / "not_in_shift.toml"
    sc.write_text(_event("J2", "{ at = 1.0 }"))
    res = CliRunner().invoke(cli, ["sim", str(j1_only_cell), "--scenario", str(sc),
                                   "--virtual-time", "--json"])
    assert res.exit_code == 2, res.output
    err = json.loads(res.stdout)
    (p,) = err["problems"]
    assert p["file"].endswith("not_in_shift.toml") and p["key"] == "events[0].job"


def _sim(examples, tmp_path, text):
    sc = tmp_path / "sc.toml"
    sc.write_text(PAPER_PLAN + text)
    res = CliRunner().invoke(cli, ["sim", str(examples / "paper_cell.toml"), "--scenario",
                                   str(sc), "--virtual-time", "--json"])
    return res, json.loads(res.stdout)


def test_an_event_after_the_job_ended_is_recorded_as_unfired(examples, tmp_path):
    """J1 with the paper's plan at nominal times ends at 85 s (levels of 60 and 25 s)."""
    res, out = _sim(examples, tmp_path, _event("J1", "{ at = 500.0 }"))
    assert res.exit_code == 0
    check_sim_json(out, {"weight"})  # §6's keys intact, `unfired` the only addition
    j1, j2 = out["jobs"]
    assert j1["makespan"] == pytest.approx(85.0)
    (u,) = j1["unfired"]
    assert (u["source"], u["message"], u["task"], u["when"]) == ("human", "delegate", "T5",
                                                                 {"at": 500.0})
    assert u["reason"].startswith("never fired: the job ended at 85 s")
    assert j1["messages"] == [] and "unfired" not in j2


def test_an_event_of_j1_never_acts_in_j2(examples, tmp_path):
    """at = 100 s is after J1's end (85 s): it must not fire 15 s into J2 (J2 has T5)."""
    _, out = _sim(examples, tmp_path, _event("J1", "{ at = 100.0 }"))
    j1, j2 = out["jobs"]
    assert [u["when"] for u in j1["unfired"]] == [{"at": 100.0}]
    assert j2["messages"] == []


def test_a_trigger_that_never_came_is_recorded_with_its_task(examples, tmp_path):
    """An emergency stop at 3 s that never clears ends J1 in fault: T9 is never done."""
    text = (_event("J1", "{ at = 3.0 }", "emergency_stop", "robot", None)
            + _event("J1", '{ after_done = "T9" }'))
    res, out = _sim(examples, tmp_path, text)
    (j1,) = out["jobs"]
    assert "fault" in j1
    (u,) = j1["unfired"]
    assert u["when"] == {"after_done": "T9"} and "T9 was never done" in u["reason"]


def test_a_robot_failure_of_one_job_never_fires_in_the_next(tmp_path) -> None:
    """DESIGN §5: an event names its job. J1's T3 is done by 30 s, so the failure finds no
    T3 to fail in J1; J2's T3 must not fail in its place."""
    import json
    import subprocess
    import sys
    from pathlib import Path

    scen = tmp_path / "fail.toml"
    scen.write_text('[[events]]\njob = "J1"\nwhen = { at = 30.0 }\nsource = "robot"\n'
                    'message = "fail"\ntask = "T3"\n')
    cell = Path(__file__).resolve().parents[2] / "examples" / "paper_cell.toml"
    r = subprocess.run([sys.executable, "-m", "cellctl", "sim", str(cell), "--scenario",
                        str(scen), "--json"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    jobs = json.loads(r.stdout)["jobs"]
    assert [j["job"] for j in jobs] == ["J1", "J2"]
    assert not [e for j in jobs for e in j["timeline"] if e["outcome"] == "failed"]
