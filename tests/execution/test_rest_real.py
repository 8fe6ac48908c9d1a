"""`[scheduler] rest = "real"` (DESIGN §3.4): the job's end rest follows the real job quality.

Hand-worked on the small cell with an average metric on H1 (load 1, bound 0.6): plain level
by level, H1 then B for the human, A then R1 for the robot. The metric over the job is
t_H1 / c, so the job must last t_H1 / 0.6: with H1 at 24 s (nominal 20) the work ends at 32
(R1 24-32) and the rest runs to 40; with H1 at 16 s the work ends at 24 and the rest runs to
26.67 — where the plan's pause (c = 33.33 s, from the nominal 20 s) would end every job.
Then on seeded random cells with slower operators (single- and multi-job shifts): no job ends
over a bound, and a job that rests ends exactly at its bound (no longer than needed).
"""

from __future__ import annotations

from dataclasses import replace

import pytest
from exec_cases import sibling

from cellctl.core.cellfile import parse_cell
from cellctl.core.scenario import Scenario
from cellctl.runtime.sim.simulate import fixed_planner, simulate
from cellctl.study.families import shift_scenario, study_random_cell
from cellctl.study.runner import cached_planner

make_plan = sibling("conftest").make_plan
SMALL = sibling("conftest").SMALL_CELL


def _cell(rest: str):
    data = {**SMALL, "metrics": [{"name": "weight", "kind": "average", "bound": 0.6}],
            "tasks": {**SMALL["tasks"], "H1": {**SMALL["tasks"]["H1"], "loads": {"weight": 1}}},
            "scheduler": {"rest": rest}}
    return parse_cell(data)


def _run(rest: str, h1: float):
    cell = _cell(rest)
    plan = make_plan(cell, "J", [["H1"], ["B"]], [["A"], ["R1"]])
    plan = replace(plan, cycle_time=20.0 / 0.6)  # the MILP's pause at nominal times
    sc = Scenario(seed=0, human_durations={"H1": h1})
    (job,) = simulate(cell, sc, planner=fixed_planner({"J": plan}), reschedule=False
                      ).result["jobs"]
    return job


@pytest.mark.parametrize(("h1", "work_end", "end"), [(24.0, 32.0, 40.0),
                                                     (16.0, 24.0, 16.0 / 0.6)])
def test_the_rest_lasts_what_the_real_metric_needs(h1, work_end, end):
    job = _run("real", h1)
    (rest,) = [e for e in job["timeline"] if e["outcome"] == "pause"]
    assert rest["start"] == pytest.approx(work_end)
    assert rest["end"] == pytest.approx(end, abs=0.011)  # the first scan at its need
    assert "weight" in rest["reason"]
    assert job["makespan"] == pytest.approx(end, abs=0.011)
    assert job["metrics"]["weight"] == pytest.approx(0.6, abs=1e-4)  # at its bound, not under


@pytest.mark.parametrize(("h1", "over"), [(24.0, True), (16.0, False)])
def test_the_plans_pause_is_blind_to_the_real_times(h1, over):
    job = _run("plan", h1)
    assert job["makespan"] == pytest.approx(max(20.0 / 0.6, h1 + 8.0), abs=0.011)
    assert (job["metrics"]["weight"] > 0.6 + 1e-3) is over


def test_no_rest_when_the_real_metric_is_within_its_bound():
    job = _run("real", 12.0)  # 12 / 20 (R1 12-20, B 12-18) = 0.6: at the bound, no rest
    assert all(e["outcome"] != "pause" for e in job["timeline"])


def _shift_jobs(rest: str, seeds, jobs: int):
    out = []
    for s in seeds:
        cell = study_random_cell(s)
        # several jobs: the summed metric (a budget over the shift) would soon make them
        # infeasible; the average one is the rest's concern
        metrics = cell.metrics if jobs == 1 else tuple(m for m in cell.metrics
                                                       if m.kind == "average")
        cell = replace(cell, shift=cell.shift * jobs, metrics=metrics,
                       scheduler=replace(cell.scheduler, rest=rest))
        sc = shift_scenario(cell, "slow", s)
        r = simulate(cell, sc, planner=cached_planner).result
        assert r["shift"].get("fault") is None
        out.extend((cell, j) for j in r["jobs"])
    return out


def test_random_cells_with_slower_operators_end_no_job_over_a_bound():
    over_plan = 0
    for jobs, seeds in ((1, range(6)), (3, range(2))):
        for cell, j in _shift_jobs("real", seeds, jobs):
            for m in cell.metrics:
                if m.kind == "average":
                    assert j["metrics"][m.name] <= m.bound + 1e-6, (cell.name, j["job"])
                    if any(e["outcome"] == "pause" for e in j["timeline"]):
                        # no longer than needed: an earlier end would be over the bound
                        assert j["metrics"][m.name] == pytest.approx(m.bound, abs=1e-4)
        over_plan += sum(j["metrics"][m.name] > m.bound + 1e-6
                         for cell, j in _shift_jobs("plan", seeds, jobs)
                         for m in cell.metrics if m.kind == "average")
    assert over_plan > 0  # the plan's pause at nominal times does leave jobs over the bound
