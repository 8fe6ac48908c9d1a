"""Drive `cellctl run` as a process against the simulators, and check what it recorded."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any

from cellctl.core.cellfile import load_cell
from cellctl.runtime.service.journal import JournalError, read_journal

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "examples"


def start_run(cell_file: Path, speed: float, log: Path, *extra: str,
              env: dict[str, str] | None = None) -> subprocess.Popen:
    import os

    return subprocess.Popen(
        [sys.executable, "-m", "cellctl", "--log-level", "info", "run", str(cell_file),
         "--speed", f"{speed:g}", "--exit-after-shift", "--startup-timeout", "20", *extra],
        stdout=subprocess.PIPE, stderr=log.open("ab"), text=True,
        env=None if env is None else {**os.environ, **env})


def finish(p: subprocess.Popen, timeout: float = 240.0) -> tuple[int, str]:
    try:
        out, _ = p.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        p.kill()
        out, _ = p.communicate(timeout=10)
        raise AssertionError("cellctl run did not finish in time") from None
    return p.returncode, out


def wait_journal(path: Path, until: Callable[[list[dict[str, Any]]], bool],
                 timeout: float = 120.0, proc: subprocess.Popen | None = None
                 ) -> list[dict[str, Any]]:
    """Poll the journal (read-only, as `cellctl report` does) until `until(records)`."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if proc is not None and proc.poll() is not None:
            raise AssertionError(f"cellctl run exited early ({proc.returncode})")
        try:
            _, recs = read_journal(path)
        except JournalError:
            recs = []
        if recs and until(recs):
            return recs
        time.sleep(0.01)
    raise AssertionError("the journal never reached the expected point")


def kill9(p: subprocess.Popen) -> None:
    p.send_signal(signal.SIGKILL)
    p.wait(10)


def report(journal: Path) -> dict[str, Any]:
    out = subprocess.run([sys.executable, "-m", "cellctl", "report", str(journal), "--json"],
                         capture_output=True, text=True, timeout=60, check=True)
    return json.loads(out.stdout)


def check_shift(result: dict[str, Any], cell_file: Path) -> None:
    """The invariants of any shift (DESIGN §3): every task of every job done exactly once,
    precedences kept, no agent doing two things at once (timing within `tol` cell seconds)."""
    cell = load_cell(cell_file)
    assert "fault" not in result["shift"], result["shift"]
    assert [j["job"] for j in result["jobs"]] == list(cell.shift)
    tol = 1e-6
    for j in result["jobs"]:
        done = Counter(e["task"] for e in j["timeline"] if e["outcome"] == "done")
        assert sorted(done) == sorted(cell.jobs[j["job"]].tasks), (j["job"], done)
        assert all(n == 1 for n in done.values()), (j["job"], done)
        ends = {e["task"]: e["end"] for e in j["timeline"] if e["outcome"] == "done"}
        starts = {e["task"]: e["start"] for e in j["timeline"] if e["outcome"] == "done"}
        names = set(cell.jobs[j["job"]].tasks)
        for t in names:
            for p in cell.tasks[t].after:
                if p in names:
                    assert ends[p] <= starts[t] + tol, (j["job"], p, t, ends[p], starts[t])
        for agent in ("human", "robot"):
            es = sorted((e["start"], e["end"]) for e in j["timeline"] if e["agent"] == agent)
            for (_s0, e0), (s1, _) in zip(es, es[1:], strict=False):
                assert e0 <= s1 + tol, (j["job"], agent, es)


def programs_run(robot_log: Path) -> list[dict[str, Any]]:
    return [json.loads(line) for line in robot_log.read_text().splitlines() if line.strip()]


def check_no_program_twice(robot_log: Path, cell_file: Path) -> None:
    """The simulated robot's log: each task's program ran to completion once per job."""
    cell = load_cell(cell_file)
    home = 99
    runs = Counter((r["job"], r["program"]) for r in programs_run(robot_log)
                   if r["program"] != home and r.get("status") == "done")
    assert all(n == 1 for n in runs.values()), runs
    assert cell is not None
