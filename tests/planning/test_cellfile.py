"""Every bad-input case of DESIGN §4: the message names the file, the key path and the fault."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from cellctl.core.cellfile import CellFileError, load_cell

GOOD = """
[cell]
name = "c"
[[metrics]]
name = "weight"
kind = "average"
bound = 1.1
[tasks.A]
robot = { cost = 0.1, time = 12, program = 1 }
human = { cost = 0.4, time = 15 }
loads = { weight = 2 }
[tasks.B]
human = { cost = 0.4, time = 15 }
after = ["A"]
[jobs.J1]
tasks = ["A", "B"]
[shift]
jobs = ["J1"]
"""


def write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "cell.toml"
    p.write_text(text)
    return p


def errors(tmp_path: Path, text: str) -> str:
    p = write(tmp_path, text)
    with pytest.raises(CellFileError) as e:
        load_cell(p)
    msg = str(e.value)
    assert str(p) in msg
    return msg


def test_good_file_loads(tmp_path: Path) -> None:
    cell = load_cell(write(tmp_path, GOOD))
    assert list(cell.tasks) == ["A", "B"]
    assert cell.tasks["A"].number == 1 and cell.tasks["B"].number == 2
    assert cell.tasks["B"].robot.able is False


@pytest.mark.parametrize("old, new, key, words", [
    ('name = "c"', 'name = "c"\ncolour = "red"', "cell.colour", "unknown key"),
    ("human = { cost = 0.4, time = 15 }\nloads", "human = { cost = 0.4, tme = 15 }\nloads",
     "tasks.A.human.tme", "unknown key"),
    ("human = { cost = 0.4, time = 15 }\nloads", "human = { cost = 0.4 }\nloads",
     "tasks.A.human.time", "missing"),
    ("time = 12", "time = -3", "tasks.A.robot.time", "> 0"),
    ("time = 12", "time = 0", "tasks.A.robot.time", "> 0"),
    ("time = 12", 'time = "12"', "tasks.A.robot.time", "must be a number"),
    ('after = ["A"]', 'after = ["A", "Z"]', "tasks.B.after", "unknown task 'Z'"),
    ("loads = { weight = 2 }", "loads = { noise = 2 }", "tasks.A.loads.noise",
     "not declared"),
    ('tasks = ["A", "B"]', 'tasks = ["A", "B", "C"]', "jobs.J1.tasks", "unknown task 'C'"),
    ('jobs = ["J1"]', 'jobs = ["J1", "J9"]', "shift.jobs", "unknown job 'J9'"),
    ("bound = 1.1", "bound = 0", "metrics[0].bound", "> 0"),
    ("bound = 1.1", "bound = -2", "metrics[0].bound", "> 0"),
    ('kind = "average"', 'kind = "mean"', "metrics[0].kind", "average, summed"),
    ("[tasks.B]\nhuman = { cost = 0.4, time = 15 }",
     "[tasks.B]\nhuman = { able = false }\nrobot = { able = false }",
     "tasks.B", "no agent is able"),
    ("[tasks.B]\nhuman = { cost = 0.4, time = 15 }", "[tasks.B]", "tasks.B", "no agent is able"),
    ('jobs = ["J1"]', 'jobs = ["J1"]\n[robot]\nprogram = 5', "robot.program",
     "must be a string"),
    ('jobs = ["J1"]', 'jobs = ["J1"]\n[robot]\nprogramme = "x.urp"', "robot.programme",
     "unknown key"),
    ("cost = 0.1", "cost = inf", "tasks.A.robot.cost", "finite"),
    ("time = 12", "time = nan", "tasks.A.robot.time", "finite"),
    ("bound = 1.1", "bound = inf", "metrics[0].bound", "finite"),
    ("loads = { weight = 2 }", "loads = { weight = nan }", "tasks.A.loads.weight", "finite"),
    ("robot = { cost = 0.1, time = 12, program = 1 }", "robot = { able = false, time = 12 }",
     "tasks.A.robot.time", "contradicts able = false"),
    ('jobs = ["J1"]', 'jobs = ["J1"]\n[robot]\nmodbus_port = "x"', "robot.modbus_port",
     "integer 1..65535"),
    ('jobs = ["J1"]', 'jobs = ["J1"]\n[robot]\nhost = 5', "robot.host", "must be a string"),
    ('jobs = ["J1"]', 'jobs = ["J1"]\n[robot]\nhome_time = -5', "robot.home_time", "> 0"),
    ('jobs = ["J1"]', 'jobs = ["J1"]\n[robot]\nhome_program = 0', "robot.home_program",
     "integer 1..65535"),
    ('jobs = ["J1"]', 'jobs = ["J1"]\n[panel]\nnode_id = 200', "panel.node_id",
     "integer 1..127"),
    ('jobs = ["J1"]', 'jobs = ["J1"]\n[panel]\nheartbeat_timeout_ms = -5',
     "panel.heartbeat_timeout_ms", "> 0"),
    ('jobs = ["J1"]', 'jobs = ["J1"]\n[journal]\npath = 5', "journal.path", "must be a string"),
    ('jobs = ["J1"]', 'jobs = ["J1"]\n[monitoring]\nstream = "tcp://x:1"', "monitoring.stream",
     "udp://HOST:PORT"),
])
def test_bad_input(tmp_path: Path, old: str, new: str, key: str, words: str) -> None:
    assert old in GOOD
    msg = errors(tmp_path, GOOD.replace(old, new, 1))
    line = next((ln for ln in msg.splitlines() if f": {key}: " in ln), None)
    assert line is not None, msg
    assert words in line, line


def test_precedence_cycle_is_named(tmp_path: Path) -> None:
    text = GOOD.replace("[tasks.B]", '[tasks.C]\nhuman = { time = 1 }\nafter = ["B"]\n[tasks.B]')
    text = text.replace("loads = { weight = 2 }", 'loads = { weight = 2 }\nafter = ["C"]')
    msg = errors(tmp_path, text)
    assert "precedence cycle" in msg
    cyc = msg.split("precedence cycle: ")[1].splitlines()[0]
    assert set(cyc.split(" -> ")) == {"A", "B", "C"}
    parts = cyc.split(" -> ")
    assert parts[0] == parts[-1]


def test_self_precedence(tmp_path: Path) -> None:
    msg = errors(tmp_path, GOOD.replace('after = ["A"]', 'after = ["B"]'))
    assert "tasks.B.after" in msg


def test_syntax_error_names_the_file(tmp_path: Path) -> None:
    msg = errors(tmp_path, GOOD + "\n[tasks.A\n")
    assert "not valid TOML" in msg


def test_all_problems_reported_at_once(tmp_path: Path) -> None:
    text = GOOD.replace("time = 12", "time = -1").replace('jobs = ["J1"]', 'jobs = ["X"]')
    msg = errors(tmp_path, text)
    assert "tasks.A.robot.time" in msg and "shift.jobs" in msg


def test_missing_file() -> None:
    with pytest.raises(CellFileError) as e:
        load_cell("/nonexistent/cell.toml")
    assert "cannot read" in str(e.value)


def test_hardware_sections_optional(tmp_path: Path) -> None:
    cell = load_cell(write(tmp_path, GOOD))
    assert cell.robot is None and cell.panel is None and cell.journal is None


def test_duplicate_task_numbers(tmp_path: Path) -> None:
    msg = errors(tmp_path, GOOD.replace("[tasks.B]\n", "[tasks.B]\nnumber = 1\n"))
    assert "tasks.B.number" in msg


@pytest.mark.parametrize("cmd", ["validate", "plan"])
def test_cli_exit_2_without_traceback(tmp_path: Path, cmd: str) -> None:
    p = write(tmp_path, GOOD.replace("time = 12", "time = -1"))
    args = [sys.executable, "-m", "cellctl", cmd, str(p)] + (["--job", "J1"] if cmd == "plan"
                                                            else [])
    r = subprocess.run(args, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    assert "tasks.A.robot.time" in r.stderr
    assert "Traceback" not in r.stderr
    assert r.stdout == ""


@pytest.mark.parametrize("old, new, key", [
    ("bound = 1.1", "bound = 0", "metrics[0].bound"),
    ('kind = "average"', 'kind = "mean"', "metrics[0].kind"),
    ('tasks = ["A", "B"]', 'tasks = ["A", "B"]\nname = "x"', "jobs.J1.name"),
    ("robot = { cost = 0.1, time = 12, program = 1 }", 'robot = { able = "no" }',
     "tasks.A.robot.able"),
])
def test_one_mistake_one_message(tmp_path: Path, old: str, new: str, key: str) -> None:
    """A broken declaration is reported where it is, not again wherever it is used."""
    assert old in GOOD
    msg = errors(tmp_path, GOOD.replace(old, new, 1))
    lines = [ln for ln in msg.splitlines() if ": " in ln and not ln.startswith("error")]
    assert len(lines) == 1 and f": {key}: " in lines[0], msg


def test_not_utf8_is_a_clean_error(tmp_path: Path) -> None:
    p = tmp_path / "cell.toml"
    p.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(CellFileError) as e:
        load_cell(p)
    assert str(p) in str(e.value) and "not UTF-8" in str(e.value)


def test_an_empty_shift_is_named_and_refused(tmp_path: Path) -> None:
    p = tmp_path / "c.toml"
    p.write_text('[tasks.T1]\nhuman = { time = 5.0, cost = 0.5 }\n[jobs.J1]\ntasks = ["T1"]\n'
                 '[shift]\njobs = []\n')
    with pytest.raises(CellFileError) as e:
        load_cell(p)
    assert "shift.jobs" in str(e.value) and "c.toml" in str(e.value)
