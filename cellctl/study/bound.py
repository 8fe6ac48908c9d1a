"""The limit a shift's real durations allow, from one execution of it (DESIGN §9, study).

Per job: max(human work, robot work, longest precedence path), then at least the rest the
metrics need under the cell's `[scheduler] rest` (the plan's pause, or the real metrics' need
from the job quality reached at these ends: `with_rest`), where the
work is what the agents really did (each task by the agent that finished it, at its real
duration; the robot's failed attempts and homing are robot work too) and the path runs over
the job's precedences at those durations. No schedule of that work can end earlier, so
(plain − bound) is the most any policy could gain on the shift.

The order bound adds the human's order (DESIGN §3.3: only messages change it) to the
precedences: no policy that keeps it can end a job before the longest path through the
precedences and the human's chain of tasks, so (plain − order bound) is what a policy can
gain without reordering the operator's work.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from cellctl.core.jobquality import HumanWork, update_state
from cellctl.core.model import Cell, JobQualityState, Level, Plan
from cellctl.core.rest import rest_end


def plan_from_json(j: dict[str, Any]) -> Plan:
    """A `sim --json` job's plan as a Plan (its levels and c; scores not kept)."""
    p = j["plan"]
    levels = tuple(Level(cycle_time=lv["cycle_time"], human=tuple(lv["human"]),
                         robot=tuple(lv["robot"])) for lv in p["levels"])
    return Plan(job=j["job"], status=p["status"], objective=p["objective"],
                cycle_time=p["cycle_time"], levels=levels, metrics={}, solver=p["solver"],
                solve_time_s=0.0, gap=p["gap"])


def longest_path(durations: dict[str, float], preds: dict[str, tuple[str, ...]]) -> float:
    """The longest chain of precedences at the given durations (tasks without one: 0)."""
    finish: dict[str, float] = {}

    def end(t: str) -> float:
        if t not in finish:
            finish[t] = durations.get(t, 0.0) + max(
                (end(p) for p in preds.get(t, ()) if p in durations), default=0.0)
        return finish[t]

    return max((end(t) for t in durations), default=0.0)


def job_work(j: dict[str, Any]) -> dict[str, tuple[str, float]]:
    """Each done task of a `sim --json` job: (agent, real duration)."""
    return {e["task"]: (e["agent"], e["end"] - e["start"]) for e in j["timeline"]
            if e["outcome"] == "done"}


def job_bound(cell: Cell, j: dict[str, Any], *, human_order: bool = False) -> float:
    """The work bound of one job of a `sim --json` result (human_order: the order bound),
    before its rest."""
    done = job_work(j)
    human = sum(d for a, d in done.values() if a == "human")
    robot = sum(e["end"] - e["start"] for e in j["timeline"] if e["agent"] == "robot")
    preds = cell.predecessors(j["job"])
    if human_order:
        chain = [e["task"] for e in sorted(j["timeline"], key=lambda e: e["start"])
                 if e["agent"] == "human" and e["outcome"] == "done"]
        for a, b in zip(chain, chain[1:], strict=False):
            preds[b] = preds[b] + (a,)
    path = longest_path({t: d for t, (_, d) in done.items()}, preds)
    return max(human, robot, path)


def with_rest(cell: Cell, result: dict[str, Any],
              makespan: Callable[[dict[str, Any]], float]) -> list[float]:
    """Each job's least end given a least makespan per job, with at least the rest the
    metrics need (the cell's `[scheduler] rest`: the real metrics' need from the job quality
    reached so far at these ends, or the plan's pause), updateJQ folding each job in."""
    state = JobQualityState()
    out = []
    for j in result["jobs"]:
        ms = makespan(j)
        human = [HumanWork(t, d) for t, (a, d) in job_work(j).items() if a == "human"]
        plan = plan_from_json(j) if j["plan"]["levels"] else None
        rest = rest_end(cell, plan, state, human, ms, cell.scheduler.rest)
        c = rest.end if rest is not None else ms
        state = update_state(cell, state, human, c)
        out.append(round(c, 6))
    return out


def shift_bound(cell: Cell, result: dict[str, Any], *, human_order: bool = False) -> float:
    """The lower bound of a whole shift: its jobs' bounds with their rests, summed (jobs run
    one after another)."""
    return round(sum(with_rest(cell, result, lambda j: job_bound(
        cell, j, human_order=human_order))), 6)
