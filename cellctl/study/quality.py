"""The job quality of one study run (DESIGN §9 "Study"): what the operator ended up with.

Per job, each metric's value over the shift so far at the job's end (the run's `metrics`, the
values the next plan starts from) and whether any is over its bound — average metrics apart,
since only they depend on durations and the rest (§12: a summed metric is the plan's and the
messages' doing); over the shift, each metric's final value; the operator's real work and the
attractiveness (cost w_H, lower is better) of the tasks they ended up doing — the delegation
families show there what the messages did to the operator's load.
"""

from __future__ import annotations

from typing import Any

from cellctl.core.model import Agent, Cell

_EPS = 1e-6


def job_quality(cell: Cell, r: dict[str, Any]) -> dict[str, Any]:
    """The job-quality measures of one `sim --json` result (see the module's docstring)."""
    jobs = r["jobs"]
    per_job = [{m.name: j["metrics"].get(m.name) for m in cell.metrics} for j in jobs]

    def over(values: dict[str, float | None], kinds: tuple[str, ...]) -> bool:
        return any(v is not None and v > m.bound + _EPS
                   for m in cell.metrics if m.kind in kinds for v in (values[m.name],))

    done = [e for j in jobs for e in j["timeline"]
            if e["agent"] == Agent.HUMAN.value and e["outcome"] == "done"]
    return {
        "job_metrics": per_job,
        "shift_metrics": {m.name: r["shift"]["metrics"].get(m.name) for m in cell.metrics},
        "jobs": len(jobs),
        "jobs_over": sum(1 for v in per_job if over(v, ("average", "summed"))),
        "jobs_over_average": sum(1 for v in per_job if over(v, ("average",))),
        "work_human": round(sum(e["end"] - e["start"] for e in done), 6),
        "cost_human": round(sum(cell.tasks[e["task"]].cost(Agent.HUMAN) for e in done), 6),
        "rest": round(sum(e["end"] - e["start"] for j in jobs for e in j["timeline"]
                          if e["outcome"] == "pause"), 6),
    }
