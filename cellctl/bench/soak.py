"""`bench` part `soak`: an 8-hour shift in virtual time through the journal (DESIGN §9).

The paper's cell with a shift of 320 jobs (J1 and J2 in turn, each its own name so that the
scenario's robot failures, e-stops and human messages recur every few jobs), on the in-process
simulated cell with a virtual clock; every scan's records go through the journal's writer
thread into a real SQLite file (`synchronous=FULL`) as in `cellctl run`. Measured: peak RSS and
its growth from hour 1 to hour 8 of the shift, journal bytes per job, the time a restart takes
to resume from that journal (open with its integrity check, read, fold, find the resume
point: `resume_journal_s`), the time a real `cellctl run` restarted on that journal over the
simulated buses takes from process start to its first scan (`resume_s`, bench/resume.py),
and — from a short live run over the buses (bench part `bus`'s session), as DESIGN §12
asks — the scan's p99 jitter with a slow disk (a test-only delay before each commit) beside
the same run without it (p99 over every scan of each session).
"""

from __future__ import annotations

import os
import resource
import tempfile
import time
from pathlib import Path
from typing import Any

from cellctl.bench.resume import full_resume
from cellctl.core.cellfile import parse_cell
from cellctl.core.scenario import parse_scenario
from cellctl.examples import PAPER_CELL
from cellctl.runtime.scan.loop import ScanRunner
from cellctl.runtime.service.journal import Journal
from cellctl.runtime.service.journal_writer import DELAY_ENV, JournalWriter
from cellctl.runtime.service.record import Recorder, to_record
from cellctl.runtime.service.resume import resume_point
from cellctl.runtime.sim.simulate import milp_planner
from cellctl.runtime.sim.world import SimWorld
from cellctl.runtime.sim.wrist import sim_monitor

HOUR = 3600.0
SLOW_DISK_MS = 50.0
EVERY = 8  # a robot failure, an e-stop and a delegate every this many jobs


def _rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def _soak_text(jobs: int) -> str:
    """The soak's cell file: the paper's tasks and metrics, `jobs` jobs (J1 and J2 in turn),
    no wires (`cellctl run` gets them appended: its journal is this cell's all the same)."""
    import json
    import tomllib

    text = PAPER_CELL.read_text(encoding="utf-8")
    data = tomllib.loads(text)
    head = text.split("\n[jobs.")[0]
    names = [f"J{k + 1}" for k in range(jobs)]
    out = [head]
    for k, n in enumerate(names):
        tasks = data["jobs"]["J1" if k % 2 == 0 else "J2"]["tasks"]
        out.append(f"[jobs.{n}]\ntasks = {json.dumps(tasks)}\n")
    out.append(f"[shift]\njobs = {json.dumps(names)}\n")
    return "\n".join(out)


def _soak_cell(jobs: int) -> tuple[Any, Any, str]:
    import tomllib

    text = _soak_text(jobs)
    cell = parse_cell(tomllib.loads(text), "<soak>")
    names = list(cell.shift)
    events = []
    for k in range(0, jobs, EVERY):
        j1 = names[k]  # a J1: it has T4 for the robot and T8, T5 for the human
        events += [
            {"job": j1, "when": {"on_start": "T4"}, "delay": 2.0, "source": "robot",
             "message": "fail", "task": "T4"},
            {"job": j1, "when": {"after_done": "T8"}, "source": "human",
             "message": "delegate", "task": "T5"},
        ]
        if k + 1 < jobs:
            events.append({"job": names[k + 1], "when": {"at": 5.0}, "source": "robot",
                           "message": "emergency_stop", "clears": 4.0})
    return cell, parse_scenario({"seed": 7, "events": events}, cell), text


def run(quick: bool) -> dict[str, Any]:
    hours = 1.0 if quick else 8.0
    jobs = 45 if quick else 360  # about 80 s a job: the shift outlasts the hours
    cell, scenario, text = _soak_cell(jobs)
    with tempfile.TemporaryDirectory(prefix="cellctl-bench-soak-") as tmp:
        path = Path(tmp) / "journal.sqlite"
        journal = Journal.open(path, _with_journal(cell, path))
        journal.new_shift()
        writer = JournalWriter(journal)
        world = SimWorld(cell, scenario)
        runner = ScanRunner(cell, world, _clock(), milp_planner, sim_monitor(cell, world),
                            max_time_s=hours * HOUR + 600)
        buffer: list[dict[str, Any]] = []
        rss: dict[int, float] = {}
        done = {"jobs": 0}

        def observe(cmd: Any, level: int | None) -> None:
            rec = to_record(cmd, level)
            if rec is not None:
                rec.setdefault("t", runner.now)
                buffer.append(rec)
                done["jobs"] += rec["kind"] == "job_ended"

        def commit(now: float) -> None:
            recs = buffer[:]
            buffer.clear()
            writer.submit(recs, None)
            hour = int(now // HOUR)
            if hour not in rss and hour >= 1:
                rss[hour] = _rss_mb()
            if now >= hours * HOUR:
                runner.request_stop("finish")
                runner.stopped = True

        runner.trail.observers.append(observe)
        runner.before_output.append(commit)
        runner.run()
        writer.close(30.0)
        journal.close()
        size = sum(p.stat().st_size for p in Path(tmp).glob("journal.sqlite*"))
        journal_s = _resume_s(path, cell)
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        restart = full_resume(text, path, Path(tmp))
    first, last = rss.get(1, 0.0), rss.get(max(rss) if rss else 1, 0.0)
    jitter = _slow_disk(quick)
    return {"hours": round(runner.now / HOUR, 2), "jobs": done["jobs"],
            "rss_peak_mb": round(peak, 1), "rss_growth_mb": round(last - first, 2),
            "journal_bytes_per_job": round(size / max(1, done["jobs"])),
            "resume_journal_s": round(journal_s, 3), **restart, **jitter}


def _clock() -> Any:
    from cellctl.runtime.scan.clock import VirtualClock

    return VirtualClock()


def _with_journal(cell: Any, path: Path) -> Any:
    import dataclasses

    return dataclasses.replace(cell, journal={"path": str(path), "min_free_mb": 0})


def _resume_s(path: Path, cell: Any) -> float:
    """A restart's journal work: open (integrity check), read the shift, fold it, resume."""
    c = _with_journal(cell, path)
    t0 = time.perf_counter()
    j = Journal.open(path, c)
    records = j.records()
    resume_point(c, records)
    rec = Recorder(c)
    for r in records:
        rec.apply(r)
    rec.result(rec.last_t)
    t = time.perf_counter() - t0
    j.close()
    return t


def _slow_disk(quick: bool) -> dict[str, Any]:
    """The live session's scan p99 with every commit delayed by SLOW_DISK_MS, and without."""
    from cellctl.bench.bus import session

    base = session(quick)["scan"]
    old = os.environ.get(DELAY_ENV)
    os.environ[DELAY_ENV] = str(SLOW_DISK_MS)
    try:
        slow = session(quick, cache=False)["scan"]
    finally:
        if old is None:
            os.environ.pop(DELAY_ENV, None)
        else:
            os.environ[DELAY_ENV] = old
    return {"scan_jitter_p99_ms_slow_disk": slow["jitter_p99_ms_session"],
            "scan_jitter_p99_ms_same_run_fast_disk": base["jitter_p99_ms_session"],
            "slow_disk_delay_ms": SLOW_DISK_MS, "slow_disk_overruns": slow["overruns"]}
