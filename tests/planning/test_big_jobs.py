"""Jobs past 62 tasks: a valid plan within the deadline at any size, the numbered exact search
(numbered.py) against independent answers, the segments' polish (segment.py). No timing is
asserted: the guards are generous hang guards (DESIGN §12)."""

from __future__ import annotations

import time

import numpy as np
import pytest
from plan_checks import assert_valid

from cellctl.bench.milp import ASSEMBLY_EDGES, assembly_instance
from cellctl.core.assignment.exact import solve_exact
from cellctl.core.assignment.formulation import max_levels
from cellctl.core.assignment.groups import level_groups
from cellctl.core.assignment.ideals import Job, Prices, backward, ideals
from cellctl.core.assignment.instance import Instance, build_instance
from cellctl.core.assignment.numbered import backward_numbered
from cellctl.core.assignment.polish import polish
from cellctl.core.assignment.segment import improve_by_segments
from cellctl.core.assignment.solve import solve_instance, solve_job
from cellctl.core.assignment.start import start_plan
from cellctl.core.assignment.window import WindowInstance
from cellctl.core.cellfile import parse_cell
from cellctl.core.model import Agent, JobQualityState
from cellctl.core.randomjobs import random_cell
from cellctl.core.score import evaluate, within_bounds

GUARD_S = 60.0


def _chain_cell(n: int):
    tasks = {}
    for k in range(1, n + 1):
        t: dict = {"human": {"time": 5 + k % 7, "cost": 0.3 + (k % 5) / 10},
                   "robot": {"time": 4 + k % 9, "cost": 0.1 + (k % 3) / 10, "program": k}}
        if k % 11 == 0:
            t["loads"] = {"weight": 4.0}
        if k > 1:
            t["after"] = [f"T{k - 1}"]
        tasks[f"T{k}"] = t
    return parse_cell({"metrics": [{"name": "weight", "kind": "average", "bound": 1.0}],
                       "tasks": tasks, "jobs": {"J": {"tasks": list(tasks)}}})


@pytest.mark.parametrize("make", [lambda: _chain_cell(500), lambda: random_cell(500, 0)],
                         ids=["chain-500", "sparse-500"])
def test_a_500_task_job_gets_a_valid_plan_within_the_deadline(make) -> None:
    cell = make()
    job = next(iter(cell.jobs))
    t0 = time.perf_counter()
    plan = solve_job(cell, job, time_limit_s=2.0)
    assert time.perf_counter() - t0 < GUARD_S, "hang guard"
    assert plan.status in ("optimal", "feasible"), plan.reason
    assert plan.gap is not None and 0 <= plan.gap < 1
    assert_valid(cell, plan, JobQualityState())


@pytest.mark.parametrize("n", [60, 100, 200])
def test_the_bench_family_gets_valid_plans(n: int) -> None:
    cell = random_cell(n, 0, edge_factor=ASSEMBLY_EDGES)
    job = next(iter(cell.jobs))
    t0 = time.perf_counter()
    plan = solve_job(cell, job, time_limit_s=2.0)
    assert time.perf_counter() - t0 < GUARD_S, "hang guard"
    assert plan.ok, plan.reason
    assert plan.gap is not None and 0 <= plan.gap < 1
    assert_valid(cell, plan, JobQualityState())
    inst = assembly_instance(n, 0)
    assert [t for t in inst.tasks] == list(cell.jobs[job].tasks)


def test_the_numbered_backward_step_is_the_int64_one() -> None:
    """A 40-task job through both: the same f0 on every ideal, the same first levels."""
    job = Job(assembly_instance(40, 1))
    order, avail = ideals(job, time.perf_counter() + 60)
    for mu in (0.0, 0.3):
        prices = Prices.make(job, (mu,) * len(job.average), (0.05,) * len(job.summed))
        f0, ch = backward(job, order, avail, time.perf_counter() + 60, prices)
        g0, gh = backward_numbered(job, order, avail, time.perf_counter() + 60, prices)
        assert np.allclose([f0[d] for d in order], [g0[d] for d in order])
        for d in order[:50]:
            if d != job.full:
                a, b = ch.upto(d, f0[d] + 1.0), gh.upto(d, g0[d] + 1.0)
                assert a[0] == pytest.approx(b[0])  # the best level (ties: the first mask)
                a, b = sorted(a, key=lambda e: e[1]), sorted(b, key=lambda e: e[1])
                assert [s for _, s in a] == [s for _, s in b]
                assert np.allclose([v for v, _ in a], [v for v, _ in b])


def _renamed(inst: Instance, prefix: str) -> dict:
    ren = {t: f"{prefix}{t}" for t in inst.tasks}
    return {"tasks": tuple(ren[t] for t in inst.tasks),
            "time": {(a, ren[t]): v for (a, t), v in inst.time.items()},
            "cost": {(a, ren[t]): v for (a, t), v in inst.cost.items()},
            "edges": tuple((ren[i], ren[j]) for i, j in inst.edges)}


def test_the_numbered_exact_search_proves_a_job_past_62_tasks() -> None:
    """P (35 tasks), then M after all of P, then Q (35 tasks) after M, no metrics: M is a level
    alone, so the optimum is P's plus M's plus Q's, each at the whole job's 1 / t_Amax — the
    parts solved by the int64 exact search, the whole (71 tasks) by the numbered one."""
    p, q = (assembly_instance(35, s) for s in (1, 2))
    rp, rq = _renamed(p, "P"), _renamed(q, "Q")
    sinks = [t for t in rp["tasks"] if not any(i == t for i, _ in rp["edges"])]
    sources = [t for t in rq["tasks"] if not any(j == t for _, j in rq["edges"])]
    time_ = {**rp["time"], **rq["time"], (Agent.HUMAN, "M"): 7.0, (Agent.ROBOT, "M"): 9.0}
    cost = {**rp["cost"], **rq["cost"], (Agent.HUMAN, "M"): 0.5, (Agent.ROBOT, "M"): 0.2}
    whole = Instance(job="PMQ", tasks=rp["tasks"] + ("M",) + rq["tasks"], time=time_,
                     cost=cost, load={}, edges=rp["edges"] + rq["edges"] + tuple(
                         (s, "M") for s in sinks) + tuple(("M", s) for s in sources))
    t = whole.t_amax
    parts = 0.0
    for r in (rp, rq):
        part = WindowInstance(job="part", tasks=r["tasks"], time=r["time"], cost=r["cost"],
                              load={}, edges=r["edges"], scale=t)
        res = solve_exact(part, None, time.perf_counter() + 60)
        assert res.proven and len(part.tasks) <= 62
        parts += res.objective
    expected = parts + min(0.5 + 7.0 / t, 0.2 + 9.0 / t)
    plan = solve_instance(whole, time_limit_s=30.0)
    assert len(whole.tasks) == 71 and plan.status == "optimal"
    assert plan.objective == pytest.approx(expected, abs=1e-6)


def test_segments_keep_a_big_plan_valid_and_never_worse() -> None:
    cell = random_cell(100, 1)
    inst = build_instance(cell, next(iter(cell.jobs)))
    groups = level_groups(inst, start_plan(inst, max_levels(inst)))
    before = evaluate(inst, groups)[1]

    def seg(win, g, deadline):
        return polish(win, g, deadline)

    def value(win, g):
        _, obj, metrics = evaluate(win, g)
        return obj if within_bounds(metrics) else None

    got = improve_by_segments(inst, groups, time.perf_counter() + 1.5, seg, value)
    levels, after, metrics = evaluate(inst, got)
    assert within_bounds(metrics) and after <= before + 1e-9
    assert sorted(t for h, r in got for t in h + r) == sorted(inst.tasks)
    where = {t: k for k, (h, r) in enumerate(got) for t in h + r}
    assert all(where[i] < where[j] for i, j in inst.edges)
    assert all(inst.able(Agent.HUMAN, t) for h, _ in got for t in h)
    assert all(inst.able(Agent.ROBOT, t) for _, r in got for t in r)
