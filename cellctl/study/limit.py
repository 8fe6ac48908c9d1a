"""The clairvoyant limit of a shift, from its plain (`off`) run (DESIGN §9, §12 "Study").

Per job, in the shift's order: the shortest makespan of the run's work (core/clairvoyant.py):
each done task on the agent that finished it at its real duration, and every attempt that did
not finish — a robot task that failed or was aborted, the robot's homing after it, the part of
a task the human did before delegating it — at its real duration too: the shift's events fire
on an agent's start of a task, and no policy changes who starts a task (only messages do), so
every run of the shift does that work, and the task's finisher can take it over only once the
attempt has ended. Then at least the rest the metrics need (core/rest.py under the cell's
`[scheduler] rest`: the real metrics' need, or the plan's pause) from the job quality the
clairvoyant shift has reached so far; updateJQ folds each job in at its limit. Every policy is
measured against this one denominator: a run that keeps the agents and the rest rule cannot end
a job earlier (each job's end is at least its predecessor's end plus its makespan, and at least
where its average metrics allow). The simple bound (study/bound.py) counts the same robot work,
so the limit is never below it.
"""

from __future__ import annotations

from typing import Any

from cellctl.core.clairvoyant import clairvoyant_limit
from cellctl.core.model import Cell
from cellctl.study.bound import job_work, with_rest

Work = dict[str, tuple[str, float]]
Preds = dict[str, tuple[str, ...]]


def limit_work(j: dict[str, Any], preds: Preds) -> tuple[Work, Preds]:
    """A `sim --json` job's work for the limit: its done tasks, plus each unfinished attempt
    (`T@k`: after T's predecessors, before T's finisher) and each homing (`home@k`: after the
    attempt that ended just before it)."""
    work: Work = dict(job_work(j))
    after: dict[str, list[str]] = {t: [p for p in preds.get(t, ()) if p in work] for t in work}
    last: str | None = None  # the robot's last unfinished attempt (what a homing follows)
    for k, e in enumerate(sorted(j["timeline"], key=lambda e: (e["start"], e["end"]))):
        if e["outcome"] in ("done", "pause"):
            if e["agent"] == "robot":
                last = None
            continue
        name = f"{e['task']}@{k}"
        work[name] = (e["agent"], e["end"] - e["start"])
        if e["outcome"] == "home":
            after[name] = [last] if last is not None else []
            last = None
            continue
        after[name] = [p for p in preds.get(e["task"], ()) if p in work]
        if e["task"] in after:
            after[e["task"]].append(name)
        if e["agent"] == "robot":
            last = name
    return work, {t: tuple(ps) for t, ps in after.items()}


def shift_limit(cell: Cell, result: dict[str, Any]) -> tuple[float, list[float], int]:
    """The shift's clairvoyant limit, each job's (seconds), and how many jobs' limits are
    not proven (CBC's node limit: their best bound stands in, still a lower bound)."""
    unproven = 0

    def makespan(j: dict[str, Any]) -> float:
        nonlocal unproven
        work, preds = limit_work(j, cell.predecessors(j["job"]))
        value, proven = clairvoyant_limit(work, preds)
        unproven += not proven
        return value

    per_job = with_rest(cell, result, makespan)
    return round(sum(per_job), 6), per_job, unproven
