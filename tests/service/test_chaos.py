"""Chaos over the buses (issue 20): every part its own process, the controller killed -9 at
20 random (seeded) moments of one shift and started again each time. The shift completes;
every task is done exactly once, no agent does two things at once (entries that ended while
the controller was down say so); the simulated robot's own log shows every robot task run
exactly once per job; every human message pressed on the panel was answered."""

from __future__ import annotations

import json
import random
import sys
import time
from collections import Counter
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from cellrun import (  # noqa: E402
    EXAMPLES,
    check_no_program_twice,
    check_shift,
    finish,
    kill9,
    programs_run,
    report,
    start_run,
)
from wired import wired_cell_file  # noqa: E402

from cellctl.core.cellfile import load_cell  # noqa: E402
from cellctl.runtime.service.journal import JournalError, read_journal  # noqa: E402
from cellctl.runtime.sim.buscell import simulators  # noqa: E402

SPEED = 10.0
KILLS = 20
SEED = 20
HERE = Path(__file__).resolve().parent
pytestmark = pytest.mark.timeout(600)


def _starts(journal: Path) -> int:
    try:
        _, recs = read_journal(journal)
    except JournalError:
        return 0
    return sum(r["kind"] in ("shift_started", "resumed") for r in recs)


def test_kill9_at_20_random_moments_of_one_shift(tmp_path: Path) -> None:
    rng = random.Random(SEED)
    robot_log = tmp_path / "robot-runs.jsonl"
    log = tmp_path / "run.log"
    with simulators(EXAMPLES / "paper_cell.toml", HERE / "chaos.toml", SPEED, tmp_path,
                    robot_args=("--log", str(robot_log))) as ports:
        journal = tmp_path / "journal.sqlite"
        cell = wired_cell_file(tmp_path / "cell.toml", ports, journal)
        kills = 0
        p = start_run(cell, SPEED, log, "--json")
        while kills < KILLS:
            end = time.monotonic() + 60
            while _starts(journal) <= kills and p.poll() is None:  # running the shift
                assert time.monotonic() < end, log.read_text()[-3000:]
                time.sleep(0.01)
            time.sleep(rng.uniform(0.05, 0.6))
            if p.poll() is not None:
                break  # the shift completed first
            kill9(p)
            kills += 1
            p = start_run(cell, SPEED, log, "--json")
        rc, out = finish(p)
        assert rc == 0, log.read_text()[-4000:]
    assert kills >= KILLS // 2, kills  # most of the kills landed inside the shift
    result = json.loads(out)
    check_shift(result, cell)
    check_no_program_twice(robot_log, cell)
    c = load_cell(cell)
    ran = Counter((r["job"], r["program"]) for r in programs_run(robot_log)
                  if r.get("status") == "done" and r["program"] != 99)
    done = Counter((j["job"], c.tasks[e["task"]].robot.program) for j in result["jobs"]
                   for e in j["timeline"] if e["agent"] == "robot" and e["outcome"] == "done")
    assert ran == done, (ran, done)  # counted done exactly when the robot ran it, once
    # every human message of the scenario has its answer in the journal (pressed again by
    # the operator if the press met a dead controller), accepted or refused with a reason
    _, recs = read_journal(journal)
    answered = {(r["message"], r["task"]) for r in recs
                if r["kind"] == "reply" and r["source"] == "human"}
    assert {("delegate", "T5"), ("reassign", "T2")} <= answered, answered
    resumed = [r for r in recs if r["kind"] == "resumed"]
    assert resumed, "never resumed"
    shown = report(journal)
    down = shown["shift"]["downtime"]  # each restart's downtime, on the boot clock (one boot)
    assert len(down) == len(resumed) and {d["clock"] for d in down} == {"boot"}, down
    assert all(d["start"] <= d["end"] for d in down)
    assert shown["jobs"] == result["jobs"]
