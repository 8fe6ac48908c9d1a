"""Among optimal plans, the one with the fewest levels, then one fixed choice (DESIGN §3.1).

A second solve on the same model: the objective is held at the optimum just found (within a
relative 1e-6) and the number of used levels is minimised, with a tie-break worth less than one
level that gives every (agent, task, level) its own small weight from a hash of its names.
Proving the tie-break optimal costs far more than the first solve (measured: 30 s on a 12-task
job solved in 0.4 s), so the second solve stops once the level count is proven; the plan is then
the one this deterministic solve reaches from a deterministic start (single-threaded CBC, a
starting plan from a bounded number of moves): the same on every machine and run. A plan with
as many levels as the longest chain has tasks needs no second solve.
"""

from __future__ import annotations

import zlib

import mip

from cellctl.core.assignment.formulation import Formulation, objective_expr
from cellctl.core.assignment.groups import Chosen
from cellctl.core.assignment.instance import Instance
from cellctl.core.model import Agent

OBJECTIVE_TOL = 1e-6  # relative: plans this close to the optimum count as optimal


def tie_weight(agent: Agent, task: str, level: int) -> float:
    """A fixed pseudo-random weight in [0, 1), the same on every machine (crc32, not hash())."""
    return zlib.crc32(f"{task}|{agent.value}|{level}".encode()) / 2.0**32


def min_levels(inst: Instance) -> int:
    """No plan has fewer levels than its longest chain has tasks."""
    return max(inst.depths().values(), default=1)


def objective_cap(objective: float) -> float:
    return objective + OBJECTIVE_TOL * max(1.0, abs(objective))


def fewest_levels(inst: Instance, f: Formulation, chosen: Chosen, objective: float,
                  seconds: float) -> tuple[Chosen, bool] | None:
    """The canonical optimal plan as (agent, task, level) triples and whether it is proven.

    `chosen` is an optimal plan of `f` with objective `objective`; it is the start, so the
    answer never has more levels. None when the solver returns nothing within `seconds`.
    """
    m = f.model
    used = [m.add_var(lb=0.0, ub=1.0) for _ in range(f.levels)]
    per_level: dict[tuple[str, int], list[mip.Var]] = {}
    for (_, i, lv), v in f.x.items():
        per_level.setdefault((i, lv), []).append(v)
    for (_, lv), vs in per_level.items():
        m += used[lv - 1] >= mip.xsum(vs)
    m += objective_expr(inst, f) <= objective_cap(objective)
    m += mip.xsum(used) >= min_levels(inst)
    delta = 0.4 / max(1, len(inst.tasks))  # all the tie-breaks together: < 0.4 of a level
    m.objective = mip.xsum(used) + delta * mip.xsum(
        tie_weight(a, i, lv) * v for (a, i, lv), v in f.x.items())
    # stop once the level count is proven: an incumbent with a level too many is >= 0.6 over
    # any bound; the tie-break is then as far as CBC got, the same for the same start
    m.max_mip_gap = 0.0
    m.max_mip_gap_abs = 0.45
    m.start = [(v, 1.0 if k in chosen else 0.0) for k, v in f.x.items()]
    status = m.optimize(max_seconds=max(0.01, seconds))
    if status not in (mip.OptimizationStatus.OPTIMAL, mip.OptimizationStatus.FEASIBLE):
        return None
    out = {k for k, v in f.x.items() if v.x is not None and v.x > 0.5}
    return out, status == mip.OptimizationStatus.OPTIMAL
