"""A large-neighbourhood search for big jobs: windows of consecutive levels re-planned exactly.

On 40-task jobs CBC barely moves from its starting plan within the 2 s deadline (measured:
random-40-1 at 26.74 after 2 s, 26.17 after 20 s) and the exact search (exact.py) has far too
many ideals. But the tasks of a few consecutive levels of a plan form a small job of their own:
every task of the levels before is done, every task of the levels after waits, so no precedence
runs through the rest. Re-planning such a window exactly (with the rest's costs, cycle time and
the human's loads carried in as the window's job-quality state) can only keep or lower the
plan's objective, and keeps the plan valid. Windows slide over the plan until none improves or
the deadline comes; the order is fixed, so the plan is the same on every run.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

from cellctl.core.assignment.exact import solve_exact
from cellctl.core.assignment.groups import Groups
from cellctl.core.assignment.instance import Instance
from cellctl.core.model import Agent, MetricState
from cellctl.core.score import instance_time, level_cycle_time

WINDOW_TASKS = 13  # tasks per window, at most: the exact search answers in ~10-50 ms there
WINDOW_S = 0.25  # one window's exact search, at most
_REL = 1e-9


@dataclass(frozen=True)
class WindowInstance(Instance):
    """A window of a bigger job: its objective weighs c by the whole job's 1 / t_Amax."""

    scale: float = 1.0

    @property
    def t_amax(self) -> float:
        return self.scale


def window_instance(inst: Instance, groups: Groups, a: int, b: int) -> WindowInstance:
    """The tasks of levels a..b as a job, with the other levels' loads as its starting state.

    An average metric's constraint (t_e K0 + W_out + W_in) <= bound (t_m + c_out + c_in) is the
    window's own with t_e K0 := t_e K0 + W_out (t_e = 1) and t_m := t_m + c_out; a summed one
    starts from K0 + the rest's loads. So the window's objective plus the rest's costs and
    c_out / t_Amax is the whole plan's objective.
    """
    inside = {i for h, r in groups[a:b + 1] for i in h + r}
    out = groups[:a] + groups[b + 1:]
    human_out = [i for h, _ in out for i in h]
    c_out = sum(level_cycle_time(instance_time(inst), h, r) for h, r in out)
    state: dict[str, MetricState] = {}
    for m in inst.metrics:
        st = inst.metric_state(m.name)
        if m.kind == "summed":
            state[m.name] = MetricState(k0=st.k0 + sum(inst.load[m.name, i] for i in human_out),
                                        t_e=st.t_e, t_m=st.t_m)
        else:
            x = st.t_e * st.k0 + sum(inst.time[Agent.HUMAN, i] * inst.load[m.name, i]
                                     for i in human_out)
            state[m.name] = MetricState(k0=x, t_e=1.0, t_m=st.t_m + c_out)
    tasks = tuple(t for t in inst.tasks if t in inside)
    return WindowInstance(
        job=inst.job, tasks=tasks,
        time={k: v for k, v in inst.time.items() if k[1] in inside},
        cost={k: v for k, v in inst.cost.items() if k[1] in inside},
        load={k: v for k, v in inst.load.items() if k[1] in inside},
        edges=tuple((i, j) for i, j in inst.edges if i in inside and j in inside),
        metrics=inst.metrics, state=state, scale=inst.t_amax)


def improve_by_windows(inst: Instance, groups: Groups, deadline: float,
                       objective_of) -> Groups:
    """`groups` (a valid plan) with windows re-planned while one improves, until `deadline`.

    `objective_of(inst, groups)` scores a plan (solve.evaluate's objective), for the window's
    current share.
    """
    groups = [g for g in groups if g[0] or g[1]]
    improved = True
    while improved and time.perf_counter() < deadline:
        improved = False
        a = 0
        while a < len(groups) - 1 and time.perf_counter() < deadline:
            b, count = a, len(groups[a][0]) + len(groups[a][1])
            while b + 1 < len(groups) and count + len(groups[b + 1][0]) + len(
                    groups[b + 1][1]) <= WINDOW_TASKS:
                b += 1
                count += len(groups[b][0]) + len(groups[b][1])
            if b == a:
                a += 1
                continue
            win = window_instance(inst, groups, a, b)
            current = objective_of(win, groups[a:b + 1])
            res = solve_exact(win, current, min(deadline, time.perf_counter() + WINDOW_S))
            if res.proven and res.groups is not None and res.objective is not None and (
                    res.objective < current - _REL * max(1.0, abs(current))):
                groups = groups[:a] + [g for g in res.groups if g[0] or g[1]] + groups[b + 1:]
                improved = True
            a += 1
    return groups
