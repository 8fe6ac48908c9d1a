"""An independent exact method for the Task Assignment problem, for the tests only.

Enumerates every assignment of tasks to able agents and, for each, finds the best sequence of
levels by a dynamic programme over the sets of finished tasks (each level: any non-empty set of
tasks whose predecessors are all finished; its cycle time the larger agent load). An average
metric is met by pausing: c grows to the value the bound needs. It shares no code with
cellctl.core.assignment: it reads only the domain model.
"""

from __future__ import annotations

import itertools
from functools import cache

from cellctl.core.model import Agent, Cell, JobQualityState


def brute_force(cell: Cell, job: str, state: JobQualityState | None = None
                ) -> tuple[float, float, int] | None:
    """(objective, cycle time, fewest levels among optimal plans), or None when infeasible.

    "Optimal" as DESIGN §3.1 and the planner count it: within a relative 1e-6 of the optimum.
    """
    state = state or JobQualityState()
    names = list(cell.jobs[job].tasks)
    n = len(names)
    idx = {t: k for k, t in enumerate(names)}
    pred_mask = [0] * n
    for k, t in enumerate(names):
        for p in cell.tasks[t].after:
            if p in idx:
                pred_mask[k] |= 1 << idx[p]
    tasks = [cell.tasks[t] for t in names]
    t_amax = max(t.time(a) for t in tasks for a in (Agent.HUMAN, Agent.ROBOT) if t.able(a))
    options = [[a for a in (Agent.HUMAN, Agent.ROBOT) if t.able(a)] for t in tasks]
    found: list[tuple[float, float, int]] = []  # (objective, c, levels) per assignment, level count
    for assign in itertools.product(*options):
        # summed metrics
        ok = True
        for m in cell.metrics:
            if m.kind == "summed":
                s = state.get(m.name)
                v = s.k0 + sum(t.load(m.name) for t, a in zip(tasks, assign, strict=True)
                               if a is Agent.HUMAN)
                if v > m.bound + 1e-9:
                    ok = False
        if not ok:
            continue
        th = [t.time(a) if a is Agent.HUMAN else 0.0 for t, a in zip(tasks, assign, strict=True)]
        tr = [t.time(a) if a is Agent.ROBOT else 0.0 for t, a in zip(tasks, assign, strict=True)]
        f = _levels(tuple(pred_mask), tuple(th), tuple(tr))

        need = 0.0
        for m in cell.metrics:
            if m.kind == "average":
                s = state.get(m.name)
                num = s.t_e * s.k0 + sum(t.time(a) * t.load(m.name)
                                         for t, a in zip(tasks, assign, strict=True)
                                         if a is Agent.HUMAN)
                need = max(need, num / m.bound - s.t_m)
        cost = sum(t.cost(a) for t, a in zip(tasks, assign, strict=True))
        for k in range(1, n + 1):
            c = max(f(0, k), need)
            if c < float("inf"):
                found.append((cost + c / t_amax, c, k))
    if not found:
        return None
    best = min(o for o, _, _ in found)
    cap = best + 1e-6 * max(1.0, abs(best))
    obj, c, levels = min((e for e in found if e[0] <= cap), key=lambda e: (e[2], e[0]))
    return min(found)[0], min(found)[1], levels


def least_cycle_time(cell: Cell, job: str, assign: dict[str, Agent]) -> float:
    """The least c over every sequence of levels, each task with its agent in `assign`."""
    names = list(cell.jobs[job].tasks)
    idx = {t: k for k, t in enumerate(names)}
    pred_mask = [0] * len(names)
    for k, t in enumerate(names):
        for p in cell.tasks[t].after:
            if p in idx:
                pred_mask[k] |= 1 << idx[p]
    th = tuple(cell.tasks[t].time(Agent.HUMAN) if assign[t] is Agent.HUMAN else 0.0
               for t in names)
    tr = tuple(cell.tasks[t].time(Agent.ROBOT) if assign[t] is Agent.ROBOT else 0.0
               for t in names)
    return _levels(tuple(pred_mask), th, tr)(0, len(names))


def _levels(pred_mask: tuple[int, ...], th: tuple[float, ...], tr: tuple[float, ...]):
    """f(done, k): the least c that finishes the tasks not in `done` in at most k levels."""
    n = len(pred_mask)
    full = (1 << n) - 1

    @cache
    def f(done: int, k: int) -> float:
        if done == full:
            return 0.0
        if k == 0:
            return float("inf")
        avail = [j for j in range(n) if not done >> j & 1 and pred_mask[j] & ~done == 0]
        res = float("inf")
        for r in range(1, len(avail) + 1):
            for sub in itertools.combinations(avail, r):
                h = sum(th[j] for j in sub)
                ro = sum(tr[j] for j in sub)
                mask = done
                for j in sub:
                    mask |= 1 << j
                res = min(res, max(h, ro) + f(mask, k - 1))
        return res

    return f
