"""`cellctl study`: paired shifts, the bound, reproducibility, the command line.

The bound is checked against hand-worked values and as an invariant (no run of any policy
ends before it); the paired design by running one shift index twice.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from cellctl.core.cellfile import load_cell
from cellctl.core.clairvoyant import clairvoyant_limit
from cellctl.study import runner as study
from cellctl.study.bound import job_work, longest_path
from cellctl.study.families import FAMILIES, shift_scenario, study_random_cell
from cellctl.study.limit import limit_work
from cellctl.study.summary import aggregate

ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "examples" / "paper_cell.toml"


def test_longest_path_hand_worked():
    # A 3 -> C 4; B 5 -> C; D 1 alone: the longest chain is B, C = 9
    d = {"A": 3.0, "B": 5.0, "C": 4.0, "D": 1.0}
    assert longest_path(d, {"C": ("A", "B")}) == 9.0
    assert longest_path(d, {}) == 5.0
    assert longest_path({}, {}) == 0.0


def test_the_limit_counts_the_attempts_no_policy_avoids():
    # the robot fails T1 after 4 s and homes for 2 s; the human then does T1 (5 s); the
    # robot's T2 (3 s) needs T1. By hand: T1@ 0-4, human T1 4-9, T2 9-12 (home 4-6 fits)
    # = 12; counting only the done tasks it would be 5 + 3 = 8, below the run's own work
    j = {"job": "J", "timeline": [
        {"task": "T1", "agent": "robot", "start": 0.0, "end": 4.0, "outcome": "failed"},
        {"task": "home", "agent": "robot", "start": 4.0, "end": 6.0, "outcome": "home"},
        {"task": "T1", "agent": "human", "start": 6.0, "end": 11.0, "outcome": "done"},
        {"task": "T2", "agent": "robot", "start": 11.0, "end": 14.0, "outcome": "done"}]}
    preds = {"T1": (), "T2": ("T1",)}
    work, after = limit_work(j, preds)
    assert set(work) == {"T1", "T2", "T1@0", "home@1"}
    assert after["T1"] == ("T1@0",) and after["home@1"] == ("T1@0",)
    assert after["T2"] == ("T1",)
    assert clairvoyant_limit(work, after) == (12.0, True)
    assert clairvoyant_limit(job_work(j), preds)[0] == 8.0


def test_policies_parse_and_bad_ones_are_named():
    assert study.parse_policy("off").reschedule is False
    p = study.parse_policy("fill+lookahead")
    assert p.reschedule and p.config.reschedule == "fill" and p.config.lookahead
    assert study.parse_policy("off+lookahead").reschedule  # lookahead alone is a policy
    for bad in ("fast", "paper+margin", "paper+lookahead+x"):
        with pytest.raises(ValueError, match="unknown policy"):
            study.parse_policy(bad)


def test_families_are_seeded_and_the_slow_one_is_slower(paper_cell):
    a = shift_scenario(paper_cell, "slow", 3)
    assert a == shift_scenario(paper_cell, "slow", 3)
    assert a != shift_scenario(paper_cell, "slow", 4)
    ratios = [shift_scenario(paper_cell, "slow", s).human_durations["T7"] / 25.0
              for s in range(200)]
    spread = [shift_scenario(paper_cell, "spread", s).human_durations["T7"] / 25.0
              for s in range(200)]
    assert 1.2 < sum(ratios) / len(ratios) < 1.4  # mean 1.3 by construction
    assert 0.9 < sum(spread) / len(spread) < 1.1 and min(spread) < 0.8 < 1.2 < max(spread)
    with pytest.raises(ValueError, match="unknown study family"):
        shift_scenario(paper_cell, "tired", 0)


def test_random_cells_have_10_to_20_tasks():
    sizes = {len(study_random_cell(s).tasks) for s in range(40)}
    assert min(sizes) >= 10 and max(sizes) <= 20 and len(sizes) > 5


@pytest.fixture(scope="module")
def records():
    cell = load_cell(PAPER)
    todo = study.units(["cell", "random"], 2, 5, FAMILIES, study.DEFAULT_POLICIES, 50.0)
    return list(study.run_units(cell, todo, 1))


def test_no_policy_beats_the_bound_and_the_order_bound_is_tighter(records):
    assert len(records) == 2 * 2 * len(FAMILIES)
    for r in records:
        assert r["bound"] <= r["order_bound"] + 1e-6
        # the limit schedules the bound's work (failed attempts and homing included)
        assert r["limit"] is None or r["bound"] <= r["limit"] + 1e-6, (r["family"], r)
        for name, run in r["runs"].items():
            assert run["fault"] is None, (r["kind"], r["family"], name, run["fault"])
            assert run["makespan"] >= r["bound"] - 1e-6, (r["family"], name)
            # nor the clairvoyant limit (test_clairvoyant.py checks it against brute force)
            assert run["makespan"] >= r["limit"] - 1e-6, (r["family"], name)
        # the baseline keeps the human's order, so it cannot beat the order bound either
        assert r["runs"]["off"]["makespan"] >= r["order_bound"] - 1e-6


def test_a_shift_index_gives_the_same_numbers_again(records):
    cell = load_cell(PAPER)
    again = study.run_units(cell, study.units(["random"], 1, 5, ("slow",), ("off", "fill"),
                                              50.0), 1)
    (rec,) = list(again)
    first = next(r for r in records if r["kind"] == "random" and r["family"] == "slow"
                 and r["index"] == 0)
    assert rec["cell"] == first["cell"] and rec["bound"] == first["bound"]
    assert rec["runs"]["off"] == first["runs"]["off"]
    assert rec["runs"]["fill"] == first["runs"]["fill"]


def test_aggregate_pairs_against_off(records):
    summary = aggregate(records, study.DEFAULT_POLICIES)
    for g in summary.values():
        off = g["policies"]["off"]
        assert off["diff_s"]["mean"] == 0.0 and off["slower"] == 0
        for s in g["policies"].values():
            assert s["slower"] <= g["shifts"]


def _hand_record(index: int, bound: float, order_bound: float, off: float, fill: float
                 ) -> dict:
    run = {"fault": None, "idle_human": 0.0, "idle_robot": 0.0, "quality": None}
    return {"kind": "cell", "family": "slow", "index": index, "bound": bound,
            "order_bound": order_bound,
            "runs": {"off": {**run, "makespan": off}, "fill": {**run, "makespan": fill}}}


def test_aggregate_hand_worked():
    """Three paired shifts worked by hand. Gaps off - bound: 20, 10, 0 (sum 30); to the
    order bound: 10, 5, 0 (sum 15). fill vs off: -12, -3, +1 s, so it gains 14 s: it closes
    14/30 = 0.4667 of the gap, 14/15 = 0.9333 of the order gap, is slower on one shift, by
    1/100 = 1 % (within DESIGN §9's 2 %), and misses the 50 % target on this group."""
    from cellctl.study.summary import verdict

    recs = [_hand_record(0, 100.0, 110.0, 120.0, 108.0),
            _hand_record(1, 90.0, 95.0, 100.0, 97.0),
            _hand_record(2, 100.0, 100.0, 100.0, 101.0)]
    g = aggregate(reversed(recs), ["off", "fill"])["cell/slow"]  # records in any order
    assert g["shifts"] == 3 and g["baseline_faults"] == 0
    assert g["gap_s"]["mean"] == pytest.approx(10.0)
    fill = g["policies"]["fill"]
    assert fill["diff_s"]["mean"] == pytest.approx(-14.0 / 3, abs=1e-4)
    assert fill["diff_s"]["p50"] == pytest.approx(-3.0)
    assert fill["closed"] == pytest.approx(0.4667, abs=1e-4)
    assert fill["closed_order"] == pytest.approx(0.9333, abs=1e-4)
    assert fill["slower"] == 1 and fill["slower_2pct"] == 0
    assert fill["worst_pct"] == pytest.approx(1.0)
    assert fill["makespan_s"]["mean"] == pytest.approx((108 + 97 + 101) / 3, abs=1e-4)
    assert verdict({"cell/slow": g}, "fill") == {"policy": "fill", "meets_target": False,
                                                 "misses": ["cell/slow"]}


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "cellctl", "study", *args],
                          capture_output=True, text=True, timeout=300, cwd=ROOT)


def test_cli_on_two_workers_writes_json_and_charts(tmp_path):
    out = tmp_path / "study"
    r = _cli(str(PAPER), "--shifts", "1", "--family", "slow", "--policies", "paper,fill",
             "--jobs", "2", "--json", "--out", str(out))
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert d["policies"] == ["off", "paper", "fill"]  # the baseline is always there
    assert set(d["groups"]) == {"cell/slow", "random/slow"}
    assert {p.name for p in out.iterdir()} >= {"study.json", "shifts.jsonl",
                                               "study_cell-slow.png", "study_random-slow.png"}
    lines = (out / "shifts.jsonl").read_text().splitlines()
    assert len(lines) == 2 and all("plans" in json.loads(x) for x in lines)


@pytest.mark.parametrize(("args", "words"), [
    (["--family", "tired"], "unknown family"),
    (["--policies", "fast"], "unknown policy"),
    (["--cells", "moon"], "--cells"),
    (["--shifts", "0"], "--shifts"),
])
def test_cli_bad_options_exit_2_with_a_json_error(args, words):
    r = _cli(str(PAPER), "--json", *args)
    assert r.returncode == 2
    assert words in json.loads(r.stdout)["error"]


def test_each_shift_carries_its_scenario_as_a_scenario_file_would(records, paper_cell):
    from cellctl.core.scenario import parse_scenario

    for r in records:
        if r["kind"] != "cell":
            continue
        sc = parse_scenario(r["scenario"], paper_cell)
        assert sc == shift_scenario(paper_cell, r["family"], 5 * 100_000 + r["index"])
