"""`cellctl sim` and `cellctl diagram` as a user runs them: JSON shape, exit codes, report."""

from __future__ import annotations

import json

import pytest
from click.testing import CliRunner
from sim_json import check_sim_json

from cellctl.cli import cli


def _sim(*args):
    return CliRunner().invoke(cli, ["sim", *map(str, args)])


def test_sim_json_has_the_design_shape(examples):
    res = _sim(examples / "paper_cell.toml", "--scenario",
               examples / "scenarios" / "t5_slow.toml", "--json")
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    check_sim_json(out, {"weight"})
    assert "fault" not in out["shift"]
    assert [j["job"] for j in out["jobs"]] == ["J1", "J2"]
    for j in out["jobs"]:
        assert j["plan"]["status"] in ("optimal", "feasible")
        for e in j["timeline"]:
            assert 0 <= e["start"] <= e["end"] <= j["makespan"] + 1e-6
        done = sorted(e["task"] for e in j["timeline"] if e["outcome"] == "done")
        assert done == sorted(t for lv in j["plan"]["levels"] for t in lv["human"] + lv["robot"])
    assert out["shift"]["makespan"] == pytest.approx(sum(j["makespan"] for j in out["jobs"]))
    # the real T5 is 15 s: J1's weight metric is 15 * 9 / c if the human did T5
    j1 = out["jobs"][0]
    t5 = [e for e in j1["timeline"] if e["task"] == "T5"][0]
    if t5["agent"] == "human":
        assert t5["end"] - t5["start"] == pytest.approx(15.0)
        assert j1["metrics"]["weight"] == pytest.approx(135 / j1["makespan"], abs=1e-5)


def test_sim_json_messages_have_the_design_keys(examples):
    """The delegate/reassign scenario: messages accepted and refused, aborted and home entries."""
    res = _sim(examples / "paper_cell.toml", "--scenario",
               examples / "scenarios" / "delegate_reassign.toml", "--virtual-time", "--json")
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    check_sim_json(out, {"weight"})
    j1 = out["jobs"][0]
    # the scenario runs J1 with the paper's plan: T5 waits behind T8, so the delegate is taken
    assert j1["plan"]["solver"] == "scenario"
    assert [(m["message"], m["task"], m["result"]) for m in j1["messages"]] == [
        ("delegate", "T5", "accepted"), ("reassign", "T2", "accepted")]
    assert [e["agent"] for e in j1["timeline"] if e["task"] == "T5"] == ["robot"]
    assert [(e["agent"], e["outcome"]) for e in j1["timeline"] if e["task"] == "T2"] == [
        ("robot", "aborted"), ("human", "done")]
    assert {e["outcome"] for e in j1["timeline"]} == {"done", "aborted", "home"}


def test_no_reschedule_is_never_faster_on_t5_slow(examples):
    a = json.loads(_sim(examples / "paper_cell.toml", "--scenario",
                        examples / "scenarios" / "t5_slow.toml", "--json").stdout)
    b = json.loads(_sim(examples / "paper_cell.toml", "--scenario",
                        examples / "scenarios" / "t5_slow.toml", "--no-reschedule",
                        "--json").stdout)
    assert a["jobs"][0]["makespan"] <= b["jobs"][0]["makespan"] + 1e-6


def test_bad_scenario_exits_2_naming_file_and_key(examples, tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('[human.durations]\nT5 = -3\n[[events]]\njob = "J9"\n')
    res = _sim(examples / "paper_cell.toml", "--scenario", bad)
    assert res.exit_code == 2
    assert "bad.toml" in res.output and "human.durations.T5" in res.output
    assert "events[0].job" in res.output


_PLAN = ('[plans.J1]\nhuman = [["T7", "T8", "T5"], ["T9"]]\n'
         'robot = [["T3", "T4", "T6"], ["T1", "T2"]]\n')
_EVENT = '[[events]]\njob = "J1"\nsource = "human"\nmessage = "delegate"\ntask = "T5"\n'


@pytest.mark.parametrize("text, key, words", [
    ("seed = 1\nspeed = 2\n", "speed", "unknown"),
    ("[human]\ndurations = { T5 = 15 }\nnoise = 1\n", "human.noise", "unknown"),
    ("[robot.durations]\nT42 = 3\n", "robot.durations.T42", "unknown task"),
    ("[human.durations]\nT5 = 0\n", "human.durations.T5", ""),
    ("[robot.durations]\nT7 = 3\n", "robot.durations.T7", "not able"),
    (_EVENT + 'when = { after_done = "T8" }\n' + 'colour = "red"\n', "events[0].colour",
     "unknown"),
    (_EVENT, "events[0].when", "missing"),
    (_EVENT + 'when = { after = "T8" }\n', "events[0].when", "exactly one of"),
    (_EVENT + 'when = { after_done = "T42" }\n', "events[0].when.after_done", "unknown task"),
    (_EVENT.replace("J1", "J2") + 'when = { after_done = "T8" }\n',
     "events[0].when.after_done", "not a task of job J2"),
    (_EVENT.replace('"delegate"', '"fail"') + 'when = { at = 1.0 }\n', "events[0].message",
     ""),
    (_EVENT + 'when = { at = -1.0 }\n', "events[0].when.at", ""),
    (_EVENT + 'when = { at = 1.0 }\ndelay = -2\n', "events[0].delay", ""),
    ("events = 3\n", "events", "array of tables"),
    (_PLAN.replace("J1]", "J9]"), "plans.J9", "unknown job"),
    (_PLAN.replace('["T9"]', '[]'), "plans.J1", "does not place T9"),
    (_PLAN.replace('["T9"]', '["T9", "T5"]'), "plans.J1.human[1]", "T5 is placed twice"),
    (_PLAN.replace('["T1", "T2"]', '["T1", "T2", "T7"]').replace('"T7", "T8"', '"T8"'),
     "plans.J1.robot[1]", "robot is not able to do T7"),
    (_PLAN.replace('["T3", "T4", "T6"], ["T1", "T2"]', '["T3", "T4", "T6", "T1"], ["T2"]'),
     "plans.J1", "T1 (level 1) must be in a later level than its predecessor T3"),
    (_PLAN.replace('human = [["T7", "T8", "T5"], ["T9"]]', 'human = "T7"'), "plans.J1.human",
     "array of levels"),
    (_PLAN.replace("human =", "humans ="), "plans.J1.humans", "unknown"),
    ("[human.durations\nT5 = 15\n", "(syntax)", "not valid TOML"),
])
def test_each_bad_scenario_exits_2_naming_file_and_key(examples, tmp_path, text, key, words):
    bad = tmp_path / "bad_scenario.toml"
    bad.write_text(text)
    res = _sim(examples / "paper_cell.toml", "--scenario", bad, "--json")
    assert res.exit_code == 2, res.output
    assert "bad_scenario.toml" in res.output and key in res.output, res.output
    assert words in res.output, res.output
    assert "Traceback" not in res.output
    err = json.loads(res.stdout)  # under --json the error is one JSON object on stdout too
    assert err["status"] == "error" and "jobs" not in err
    if key != "(syntax)":
        assert any(p["key"] == key or p["key"].startswith(key) for p in err["problems"]), err


def test_missing_scenario_file_exits_2(examples, tmp_path):
    res = _sim(examples / "paper_cell.toml", "--scenario", tmp_path / "nope.toml")
    assert res.exit_code == 2 and "nope.toml" in res.output


def test_bad_cell_exits_2(tmp_path):
    bad = tmp_path / "cell.toml"
    bad.write_text('[tasks.A]\nhuman = { time = 0 }\n[jobs.J]\ntasks = ["A"]\n')
    res = _sim(bad)
    assert res.exit_code == 2 and "tasks.A.human.time" in res.output


def test_fault_exits_1_with_the_json_printed(tmp_path):
    cell = tmp_path / "small.toml"
    cell.write_text(
        '[tasks.R1]\nrobot = { time = 8, cost = 0.1 }\nhuman = { able = false }\n'
        '[tasks.H1]\nrobot = { able = false }\nhuman = { time = 20, cost = 0.4 }\n'
        '[jobs.J]\ntasks = ["R1", "H1"]\n')
    sc = tmp_path / "fail.toml"
    sc.write_text('[[events]]\njob = "J"\nwhen = { on_start = "R1" }\nsource = "robot"\n'
                  'message = "fail"\ntask = "R1"\n')
    res = _sim(cell, "--scenario", sc, "--json")
    assert res.exit_code == 1
    out = json.loads(res.stdout)
    check_sim_json(out, set())
    assert "human is not able" in out["shift"]["fault"]
    assert out["jobs"][0]["fault"] == out["shift"]["fault"]


def test_speed_and_virtual_time_exclude_each_other(examples):
    res = _sim(examples / "paper_cell.toml", "--speed", "10", "--virtual-time")
    assert res.exit_code == 2


def test_report_writes_json_and_gantt(examples, tmp_path):
    res = _sim(examples / "paper_cell.toml", "--report", tmp_path / "rep")
    assert res.exit_code == 0, res.output
    assert json.loads((tmp_path / "rep" / "sim.json").read_text())["jobs"]
    png = (tmp_path / "rep" / "gantt_J1.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("chart", ["human", "robot", "cell"])
def test_diagram_prints_mermaid(chart):
    res = CliRunner().invoke(cli, ["diagram", chart])
    assert res.exit_code == 0 and res.output.splitlines()[3] == "stateDiagram-v2"
    assert f"title: {chart} chart" in res.output


def test_diagram_without_argument_prints_markdown_with_three_mermaid_blocks():
    res = CliRunner().invoke(cli, ["diagram"])
    assert res.exit_code == 0
    lines = res.output.splitlines()
    assert lines[0].startswith("# ")
    assert [ln for ln in lines if ln.startswith("## ")] == [
        "## human chart", "## robot chart", "## cell chart"]
    assert lines.count("```mermaid") == 3 and lines.count("```") == 3
    assert not res.output.startswith("---")  # not a bare Mermaid document


@pytest.mark.parametrize("args", [
    ["plan", "{cell}", "--job", "J1", "--elapsed", "-1", "--json"],  # out of range
    ["plan", "{cell}", "--json"],  # a required option missing
    ["sim", "{cell}", "--speed", "abc", "--json"],  # not a number
])
def test_a_bad_option_under_json_is_json_on_stdout_and_exit_2(args: list[str]) -> None:
    """DESIGN §6: under --json a bad-input error is JSON on stdout too, click's own too."""
    import json
    import subprocess
    import sys
    from pathlib import Path

    cell = str(Path(__file__).resolve().parents[2] / "examples" / "paper_cell.toml")
    r = subprocess.run([sys.executable, "-m", "cellctl", *[a.format(cell=cell) for a in args]],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2, r.stderr
    assert json.loads(r.stdout)["error"]
