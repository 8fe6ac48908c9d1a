"""Checks and plan builders shared by the planning tests: plain functions, so no test module
imports another (and no test calls another)."""

from __future__ import annotations

import pytest

from cellctl.core.assignment.solve import evaluate
from cellctl.core.model import Agent, Cell, JobQualityState, Plan


def assert_valid(cell: Cell, plan: Plan, state: JobQualityState) -> None:
    job = cell.jobs[plan.job]
    placed = [t for lv in plan.levels for t in lv.human + lv.robot]
    assert sorted(placed) == sorted(job.tasks), "every task exactly once"
    assert all(lv.human or lv.robot for lv in plan.levels), "no empty level"
    level = {t: k for k, lv in enumerate(plan.levels) for t in lv.human + lv.robot}
    for t in job.tasks:
        for p in cell.tasks[t].after:
            if p in level:
                assert level[p] < level[t], f"{p} before {t}"
    cost = 0.0
    human = []
    for lv in plan.levels:
        for a in (Agent.HUMAN, Agent.ROBOT):
            ts = lv.tasks(a)
            assert all(cell.tasks[t].able(a) for t in ts), "able agents only"
            assert lv.cycle_time >= sum(cell.tasks[t].time(a) for t in ts) - 1e-9
            cost += sum(cell.tasks[t].cost(a) for t in ts)
        human += list(lv.human)
    c = sum(lv.cycle_time for lv in plan.levels)
    assert plan.cycle_time == pytest.approx(c)
    t_amax = max(cell.tasks[t].time(a) for t in job.tasks for a in (Agent.HUMAN, Agent.ROBOT)
                 if cell.tasks[t].able(a))
    assert plan.objective == pytest.approx(cost + c / t_amax), "objective recomputed"
    for m in cell.metrics:
        s = state.get(m.name)
        if m.kind == "summed":
            value = s.k0 + sum(cell.tasks[t].load(m.name) for t in human)
        else:
            value = (s.t_e * s.k0 + sum(cell.tasks[t].time(Agent.HUMAN) * cell.tasks[t].load(
                m.name) for t in human)) / (s.t_m + c)
        assert plan.metrics[m.name].value == pytest.approx(value)
        assert value <= m.bound * (1 + 1e-7) + 1e-9, f"metric {m.name} within its bound"


def one_task_per_level(inst) -> list[tuple[tuple[str, ...], tuple[str, ...]]]:
    """A poor valid start: the job's order, one task a level, its cheaper able agent."""
    groups = []
    for t in inst.order():
        a = min(inst.agents(t), key=lambda ag: (inst.cost[ag, t], ag.value))
        groups.append(((t,), ()) if a is Agent.HUMAN else ((), (t,)))
    return groups


def plan_of_groups(inst, groups) -> Plan:
    levels, objective, metrics = evaluate(inst, groups)
    return Plan(job=inst.job, status="feasible", objective=objective,
                cycle_time=sum(lv.cycle_time for lv in levels), levels=levels, metrics=metrics,
                solver="cbc", solve_time_s=0.0, gap=None)
