"""Lower bounds on a job's objective without the solver, and a plan's gap over one.

The planner reports a plan it has not proven with its gap (DESIGN §6 `gap`): taken against
the best bound known, CBC's or these (a deadline met before CBC's root node has only these).
"""

from __future__ import annotations

from cellctl.core.assignment.instance import Instance


def relative_gap(objective: float, bound: float) -> float:
    """The relative gap of a plan's objective over a lower bound on it."""
    return max(0.0, (objective - bound) / abs(objective)) if objective else 0.0


def simple_bound(inst: Instance) -> float:
    """A lower bound on the objective without the solver, for a deadline met before its root.

    Every task costs at least its cheaper agent's cost; c is at least the longest chain at the
    faster agents' times, and at least half of all the work at those times. And along any chain
    c is at least its tasks' times at the agents chosen, so each task of a chain costs at least
    its least cost + t / T (path_bound): on deep jobs the higher one (200 tasks with about 2.5
    predecessors a task: 156.6 against 146.5, the plan 170.4).
    """
    fast = {i: min(inst.time[a, i] for a in inst.agents(i)) for i in inst.tasks}
    finish: dict[str, float] = {}
    preds = inst.predecessors()
    for i in inst.order():
        finish[i] = fast[i] + max((finish[p] for p in preds[i]), default=0.0)
    c = max(max(finish.values(), default=0.0), sum(fast.values()) / 2)
    return max(path_bound(inst), sum(min(inst.cost[a, i] for a in inst.agents(i))
                                     for i in inst.tasks) + c / inst.t_amax)


def path_bound(inst: Instance) -> float:
    """The least costs plus, along the chain where it is largest, each task's least
    cost + t / T over its agents less its least cost (c >= the chosen times along a chain)."""
    least = {i: min(inst.cost[a, i] for a in inst.agents(i)) for i in inst.tasks}
    gain = {i: min(inst.cost[a, i] + inst.time[a, i] / inst.t_amax for a in inst.agents(i))
            - least[i] for i in inst.tasks}
    along: dict[str, float] = {}
    preds = inst.predecessors()
    for i in inst.order():
        along[i] = gain[i] + max((along[p] for p in preds[i]), default=0.0)
    return sum(least.values()) + max(along.values(), default=0.0)
