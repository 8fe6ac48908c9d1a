"""`cellctl plan`: the JSON of DESIGN §6, the table, and the exit codes 0 / 1 / 2."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

PAPER = Path(__file__).resolve().parents[2] / "examples" / "paper_cell.toml"
KEYS = {"job", "status", "objective", "cycle_time", "levels", "metrics", "solver",
        "solve_time_s", "gap"}


def run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "cellctl", *args], capture_output=True,
                          text=True, timeout=120)


def test_json_j2() -> None:
    r = run("plan", str(PAPER), "--job", "J2", "--k0", "weight=1.709", "--elapsed", "79",
            "--json")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert set(d) == KEYS
    assert d["status"] == "optimal" and d["job"] == "J2" and d["solver"] == "cbc"
    assert d["objective"] == pytest.approx(4.9) and d["cycle_time"] == pytest.approx(65)
    for lv in d["levels"]:
        assert set(lv) == {"cycle_time", "human", "robot"}
    human = {t for lv in d["levels"] for t in lv["human"]}
    assert not human & {"T5", "T6"}
    assert set(d["metrics"]["weight"]) == {"kind", "value", "bound"}
    assert d["metrics"]["weight"]["kind"] == "average"
    assert d["metrics"]["weight"]["bound"] == 1.1
    assert d["gap"] == 0


def test_table_j1() -> None:
    r = run("plan", str(PAPER), "--job", "J1")
    assert r.returncode == 0
    assert "objective 6.3" in r.stdout and "cycle time 85" in r.stdout
    assert "weight" in r.stdout


def test_plain_formulation_same_optimum() -> None:
    r = run("plan", str(PAPER), "--job", "J1", "--formulation", "plain", "--json")
    d = json.loads(r.stdout)
    assert d["objective"] == pytest.approx(6.3)


def test_infeasible_exit_1_with_reason(tmp_path: Path) -> None:
    cell = tmp_path / "c.toml"
    cell.write_text("""
[[metrics]]
name = "noise"
kind = "summed"
bound = 3
[tasks.A]
human = { time = 5 }
loads = { noise = 4 }
[jobs.J]
tasks = ["A"]
""")
    r = run("plan", str(cell), "--job", "J", "--json")
    assert r.returncode == 1
    d = json.loads(r.stdout)
    assert d["status"] == "infeasible"
    assert "noise" in d["reason"] and "A" in d["reason"]
    r = run("plan", str(cell), "--job", "J", "--k0", "noise=0")
    assert r.returncode == 1 and "infeasible" in r.stdout


@pytest.mark.parametrize("args, words", [
    (["--job", "J9"], "unknown job 'J9'"),
    (["--job", "J1", "--k0", "noise=1"], "unknown metric 'noise'"),
    (["--job", "J1", "--k0", "weight"], "NAME=VALUE"),
    (["--job", "J1", "--k0", "weight=abc"], "not a number"),
    (["--job", "J1", "--solver", "glpk"], "glpk"),
    (["--job", "J1", "--elapsed", "-1"], "elapsed"),
])
def test_bad_options_exit_2(args: list[str], words: str) -> None:
    r = run("plan", str(PAPER), *args)
    assert r.returncode == 2
    assert words in r.stderr
    assert "Traceback" not in r.stderr


def test_gurobi_missing_is_a_clear_error() -> None:
    # gurobi is never installed here
    r = run("plan", str(PAPER), "--job", "J1", "--solver", "gurobi")
    if r.returncode == 0:
        pytest.skip("gurobi is installed")
    assert r.returncode == 2
    assert "gurobi" in r.stderr and "not available" in r.stderr


def test_bad_input_under_json_is_json_too(tmp_path: Path) -> None:
    """Under --json a caller parsing stdout learns what is wrong: exit 2 and one JSON object."""
    bad = tmp_path / "cycle.toml"
    text = PAPER.read_text()
    assert 'after = ["T3", "T4"]' in text
    bad.write_text(text.replace('after = ["T3", "T4"]', 'after = ["T3", "T1"]', 1))  # T1 after T1
    r = run("validate", str(bad), "--json")
    assert r.returncode == 2
    d = json.loads(r.stdout)
    assert d["valid"] is False and d["status"] == "error"
    assert d["problems"] and all(set(p) == {"file", "key", "message"} for p in d["problems"])
    assert all(p["file"] == str(bad) for p in d["problems"])
    # a plan's error has the plan's keys (DESIGN §6), the why in "reason" and, as every
    # command's bad input, in "error"
    r = run("plan", str(bad), "--job", "J1", "--json")
    assert r.returncode == 2
    d = json.loads(r.stdout)
    assert set(d) == KEYS | {"reason", "error"} and d["status"] == "error"
    assert str(bad) in d["reason"] and d["error"] and d["error"] in d["reason"]
    r = run("plan", str(PAPER), "--job", "J9", "--json")
    assert r.returncode == 2
    d = json.loads(r.stdout)
    assert d["status"] == "error" and "J9" in d["reason"] and d["solver"] == "cbc"


PAUSE_CELL = """
[[metrics]]
name = "w1"
kind = "average"
bound = 1
[[metrics]]
name = "w2"
kind = "average"
bound = 1
[tasks.A]
human = { time = 10, cost = 0.5 }
loads = { w1 = 2, w2 = 3 }
[jobs.J]
tasks = ["A"]
"""


@pytest.mark.parametrize("args, c, values", [
    # hand-worked: A alone (10 s, the human only), t_Amax = 10, objective = 0.5 + c / 10;
    # c is the smallest with (t_e K0 + 10 k) / (t_m + c) <= 1 for both metrics
    ([], 30.0, {"w1": 20 / 30, "w2": 1.0}),  # 30 / c <= 1: a 20 s pause
    (["--elapsed", "60"], 10.0, {"w1": 20 / 70, "w2": 30 / 70}),  # no pause needed
    (["--elapsed", "5"], 25.0, {"w1": 20 / 30, "w2": 1.0}),  # 30 / (5 + c) <= 1
    # w2 has no --k0: it keeps its 10 s from K0 = 0, (0 + 30) / (10 + c) <= 1 -> c = 20
    (["--k0", "w1=0.5", "--elapsed", "10"], 20.0, {"w1": 25 / 30, "w2": 1.0}),
])
def test_elapsed_without_k0_counts_for_every_average_metric(
        tmp_path: Path, args: list[str], c: float, values: dict[str, float]) -> None:
    cell = tmp_path / "pause.toml"
    cell.write_text(PAUSE_CELL)
    r = run("plan", str(cell), "--job", "J", *args, "--json")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert d["status"] == "optimal"
    assert d["cycle_time"] == pytest.approx(c)
    assert d["objective"] == pytest.approx(0.5 + c / 10)
    for name, v in values.items():
        assert d["metrics"][name]["value"] == pytest.approx(v)
