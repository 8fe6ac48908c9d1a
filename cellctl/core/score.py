"""A plan's score (DESIGN §3.1): its level cycle times, c, the pause, the objective, the metrics.

One owner for what every plan is measured by: the planner's post-processing, a schedule given
by hand, the cell chart (does the plan hold a pause?) and the study's bound all call these, so
they cannot disagree about a plan. The metric formulas themselves are jobquality's.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import NamedTuple

from cellctl.core.assignment.instance import Instance
from cellctl.core.jobquality import human_load, least_cycle_time, metric_formula
from cellctl.core.model import Agent, Cell, Level, MetricValue, Plan

Groups = Sequence[tuple[Sequence[str], Sequence[str]]]  # per level: (human's, robot's) tasks
TimeOf = Callable[[Agent, str], float]  # nominal t_ai

_EPS = 1e-6


class Score(NamedTuple):
    levels: tuple[Level, ...]
    objective: float
    metrics: dict[str, MetricValue]


def instance_time(inst: Instance) -> TimeOf:
    return lambda a, i: inst.time[a, i]


def cell_time(cell: Cell) -> TimeOf:
    return lambda a, i: cell.tasks[i].time(a)


def level_cycle_time(time_of: TimeOf, human: Sequence[str], robot: Sequence[str]) -> float:
    """A level lasts as long as its longer agent's nominal load: c_l = max_a sum t_ai."""
    return max(sum(time_of(Agent.HUMAN, i) for i in human),
               sum(time_of(Agent.ROBOT, i) for i in robot))


def nominal_levels(time_of: TimeOf, groups: Groups) -> tuple[Level, ...]:
    """The non-empty levels of a level assignment, each with its nominal cycle time."""
    return tuple(Level(cycle_time=level_cycle_time(time_of, h, r), human=tuple(h),
                       robot=tuple(r)) for h, r in groups if h or r)


def evaluate(inst: Instance, groups: Groups, *, pause: bool = True) -> Score:
    """Levels with their cycle times, objective and predicted metrics of a level assignment.

    Each level lasts as long as its longer agent; if an average metric needs a longer cycle
    (the paper's pause) and `pause`, the missing time is added to the last level — the
    planner's plans have it, a schedule given by hand is scored as written.
    """
    levels = nominal_levels(instance_time(inst), groups)
    human = [i for lv in levels for i in lv.human]
    c = sum(lv.cycle_time for lv in levels)
    loads = {m.name: human_load(m.kind, ((inst.time[Agent.HUMAN, i], inst.load[m.name, i])
                                         for i in human)) for m in inst.metrics}
    if pause and levels:
        need = max((least_cycle_time(inst.metric_state(m.name), loads[m.name], m.bound)
                    for m in inst.metrics if m.kind == "average"), default=c)
        if need > c + _EPS:
            last = levels[-1]
            levels = levels[:-1] + (Level(cycle_time=last.cycle_time + need - c,
                                          human=last.human, robot=last.robot),)
            c = need
    cost = sum(inst.cost[Agent.HUMAN, i] for lv in levels for i in lv.human) + sum(
        inst.cost[Agent.ROBOT, i] for lv in levels for i in lv.robot)
    metrics = {m.name: MetricValue(kind=m.kind, bound=m.bound, value=metric_formula(
        m.kind, inst.metric_state(m.name), loads[m.name], c)) for m in inst.metrics}
    return Score(levels, cost + c / inst.t_amax, metrics)


def within_bounds(metrics: Mapping[str, MetricValue]) -> bool:
    return all(v.value <= v.bound + _EPS for v in metrics.values())


def planned_pause_end(plan: Plan, cell: Cell) -> float | None:
    """The plan's c when it holds a pause (c above the nominal level loads), else None.

    The MILP may make c_l exceed the loads so that an average metric stays under its bound
    (the paper's pause); the job then does not end before c, or the real metric the next plan
    reads would be over the bound by construction.
    """
    if plan.cycle_time is None:
        return None
    loads = sum(level_cycle_time(cell_time(cell), lv.human, lv.robot) for lv in plan.levels)
    return plan.cycle_time if plan.cycle_time > loads + _EPS else None
