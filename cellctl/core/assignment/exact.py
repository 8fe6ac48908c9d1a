"""An exact search of our own for jobs with few precedence ideals (chain-like assembly graphs).

A plan is a path through the job's ideals (ideals.py). This is where the MILP is weakest (the
level barrier's idle time is invisible to its relaxation: the chain-like jobs of the bench's
family stay 4-6 % open after 2 s) and where the ideals are few.

1. Backward, without the job-quality metrics (ideals.backward): f0(D), the least costs +
   c / t_Amax from ideal D to the end. f0(empty) is a lower bound on the optimum (metrics only
   forbid splits and add pauses). When the metric-free optimum breaks a metric, more passes
   price the metrics (Lagrange; the prices tuned by subgradient steps, dual.py) and the
   highest bound is kept.
2. Forward, with the metrics: labels (costs, c, summed loads, average loads, levels) per ideal,
   kept when no other label of the ideal is at least as good in every one, pruned when their
   priced score plus f0 is over the bound of the pass. Passes look 0.1 %, 0.2 %, 0.4 % ... above
   the lower bound; each is exhaustive below its bound, so the first plan found is optimal.
   Labels tie-break on fewer levels, then on the fixed order in which ideals, levels and splits
   are visited, so the plan is the same on every run (DESIGN §3.1).

It runs only when the ideals and their level choices are few enough, and gives up at its
deadline (the caller then has the lower bound, once computed, for the MILP's gap).
"""

from __future__ import annotations

import bisect
import time
from collections.abc import Callable
from dataclasses import dataclass
from operator import add, gt, le

from cellctl.core.assignment.dual import Dual, tune
from cellctl.core.assignment.groups import Groups
from cellctl.core.assignment.ideals import (
    NUMBERED_MAX_TASKS,
    Choices,
    Job,
    Prices,
    backward,
    ideals,
)
from cellctl.core.assignment.instance import Instance

MU_GUESS = 0.2  # the multiplier of an average metric the metric-free optimum pauses for
LAM_GUESS = 0.05  # ... and of a summed metric it breaks (objective per unit of load)
TUNE_SHARE = 0.3  # of the time left: subgradient steps on the prices from those guesses
FORWARD_MAX_CHOICES = 4_000_000  # level choices (ideals.py) up to which every pass runs
BIG_JOB_LAST_STEP = 2e-3  # above them: passes up to 0.2 % over the bound only
FIRST_STEP = 1e-3  # the first pass looks 0.1 % above f0(empty), each next one twice as far
_TOL = 1e-6  # relative: plans this close to the best count as optimal (canonical.py's too)
_EPS = 1e-9


@dataclass(frozen=True)
class ExactResult:
    groups: Groups | None  # the optimal plan's levels, None when the job is infeasible
    objective: float | None
    proven: bool  # False: the deadline came first; groups is then None
    lower_bound: float  # f0(empty): a lower bound on the optimum whenever it was computed
    ideals: tuple[list[int], dict[int, int]] | None = None  # ideals.ideals' answer, if it had one
    job: Job | None = None  # the instance as bit masks, with them


def solve_exact(inst: Instance, upper: float | None, deadline: float) -> ExactResult:
    """The optimal plan by the two steps above; `upper` is a valid plan's objective (or None)."""
    if len(inst.tasks) > NUMBERED_MAX_TASKS:  # ideals() would refuse it: no masks built
        return ExactResult(None, None, False, 0.0)
    job = Job(inst)
    found = ideals(job, deadline)
    if found is None:
        return ExactResult(None, None, False, 0.0)
    order, avail = found
    # the splits of a level, grouped by the human's loads: within a group only the splits that
    # no other beats in cost, human time and robot time (across groups all are kept)
    zero = ((0.0,) * len(job.summed), (0.0,) * len(job.average))
    groups: dict[int, dict[tuple, list[tuple]]] = {0: {zero: [(0.0, 0.0, 0.0, 0)]}}
    splits: dict[int, list[tuple]] = {}

    def grouped(s: int) -> dict[tuple, list[tuple]]:
        got = groups.get(s)
        if got is not None:
            return got
        k = s.bit_length() - 1
        acc: dict[tuple, list[tuple]] = {}
        for (sv, wv), pts in grouped(s & ~(1 << k)).items():
            for oh, orr, oc, osv, owv, ohb in job.options[k]:
                key = (tuple(map(add, sv, osv)), tuple(map(add, wv, owv)))
                acc.setdefault(key, []).extend(
                    (c + oc, h + oh, r + orr, hb | ohb) for c, h, r, hb in pts)
        got = {key: _staircase(pts) for key, pts in acc.items()}
        groups[s] = got
        return got

    def pareto(s: int) -> list[tuple]:
        """The splits of level s as (human time, robot time, cost, summed, average, humans)."""
        got = splits.get(s)
        if got is None:
            got = [(h, r, c, sv, wv, hb) for (sv, wv), pts in grouped(s).items()
                   for c, h, r, hb in pts]
            splits[s] = got
        return got

    # 1. backward, metric-free: f0 and, per ideal, its levels with what they cost to the end
    prices = Prices.make(job, (0.0,) * len(job.average), (0.0,) * len(job.summed))
    back = backward(job, order, avail, deadline, prices)
    if back is None:
        return ExactResult(None, None, False, 0.0, found, job)
    f0, choices = back
    lower = f0[0]
    dive = _dive(job, f0, choices, pareto)
    if dive[0] is not None and (upper is None or dive[0] < upper):
        upper = dive[0]
    # the metric-free optimum breaks a metric: price the metrics it breaks, tune the prices by
    # a few subgradient steps (dual.py), and keep the priced bound when it is the higher one
    mu = tuple(MU_GUESS if v else 0.0 for v in dive[1])
    lam = tuple(LAM_GUESS if v else 0.0 for v in dive[2])
    # on jobs with many level choices the labels explode well before the forward step gets far
    # above the bound (random-20-4: no plan in 30 s 2 % above it): there only a tight bound is
    # worth the time, and the time left goes to the MILP
    big = sum(1 << a.bit_count() for a in avail.values()) > FORWARD_MAX_CHOICES
    if big and (any(mu) or any(lam)):
        return ExactResult(None, None, False, lower, found, job)
    if any(mu) or any(lam):
        priced = Prices.make(job, mu, lam)
        t_pass = time.perf_counter()
        back = backward(job, order, avail, deadline, priced)
        if back is None:
            return ExactResult(None, None, False, lower, found, job)
        now = time.perf_counter()
        best = Dual(priced, *back)
        if best.bound > lower:  # else the dual's peak is nearer the metric-free prices than
            # the guess, where the step would most likely fall below both (random-20-2)
            best = tune(job, order, avail, best, pareto, now + TUNE_SHARE * (deadline - now),
                        now - t_pass)
        if best.bound > lower:
            f0, choices, prices, lower = best.f0, best.choices, best.prices, best.bound

    # 2. forward, with the metrics: passes with a growing bound, each exhaustive below it, so
    # the first pass that finds a plan has found the optimum; tight bounds prune the most
    if upper is None:
        upper = float("inf")
    mincost = _min_cost_to_go(job, order)
    priced: dict[int, list[tuple]] = {}

    def psplits(s: int) -> list[tuple]:
        got = priced.get(s)
        if got is None:
            got = sorted(((prices.of(c, max(h, r), sv, wv), max(h, r), c,
                           sv if any(sv) else (), wv if any(wv) else (), hb)
                          for h, r, c, sv, wv, hb in pareto(s)),
                         key=lambda p: (p[0], p[5]))
            priced[s] = got
        return got

    last_step = BIG_JOB_LAST_STEP if big else 8.0  # big: the passes that prove a tight bound
    step = FIRST_STEP
    while True:
        bound = lower + step * max(1.0, abs(lower))
        if bound >= upper or step > 8:  # far above f0: the last pass, up to the known plan
            bound = upper
        elif step > last_step:
            return ExactResult(None, None, False, lower, found, job)
        step *= 2
        best = _forward(job, order, f0, choices, psplits, mincost, bound, deadline, prices)
        if best is _TIMEOUT:
            return ExactResult(None, None, False, lower, found, job)
        if best is not None:
            return ExactResult(_groups(job, best[2]), best[0], True, lower, found, job)
        if bound == upper:
            break
    # nothing at or below `upper`: infeasible (or the plan behind `upper` was not valid)
    return ExactResult(None, None, upper == float("inf"), lower, found, job)


_TIMEOUT = object()


def _min_cost_to_go(job: Job, order: list[int]) -> dict[int, float]:
    cheapest = [min(o[2] for o in opts) for opts in job.options]
    total = sum(cheapest)
    out = {}
    for d in order:
        done = 0.0
        x = d
        while x:
            b = x & -x
            done += cheapest[b.bit_length() - 1]
            x ^= b
        out[d] = total - done
    return out


def _forward(job: Job, order: list[int], f0: dict[int, float],
             choices: Choices, psplits: Callable[[int], list[tuple]],
             mincost: dict[int, float], bound: float, deadline: float, prices: Prices):
    """The best plan with an objective within `bound` (and the tolerance), None, or _TIMEOUT.

    `psplits(s)`: the splits of level s as (priced score, cycle time, cost, summed loads or (),
    average loads or ()), cheapest first, so a level's scan stops at the first one too dear.
    """
    inv_t = job.inv_t
    budget = tuple(b + _EPS for b in job.budget)
    best_obj = bound
    cap = _cap(best_obj) + _EPS
    best: tuple | None = None  # (objective, levels, label)
    labels: dict[int, list[tuple]] = {0: [(0.0, 0.0, (0.0,) * len(job.summed),
                                           (0.0,) * len(job.average), 0, None)]}
    # a label: (costs, c, summed loads, average loads, levels, (parent label, level, humans))
    for d in order:
        here = labels.pop(d, None)
        if not here:
            continue
        if time.perf_counter() > deadline:  # every ideal: one can hold thousands of labels
            return _TIMEOUT
        if d == job.full:
            for lab in here:
                obj = lab[0] + max(lab[1], job.need(lab[3])) * inv_t
                if obj > cap:
                    continue
                if best is None or obj < best[0] - _TOL * max(1.0, abs(best[0])) or (
                        obj <= _cap(best[0]) and lab[4] < best[1]):
                    best = (obj, lab[4], lab)
                    best_obj = min(best_obj, obj)
                    cap = _cap(best_obj) + _EPS
            continue
        base = f0[d]
        for n_lab, lab in enumerate(here):
            if n_lab % 16 == 15 and time.perf_counter() > deadline:
                return _TIMEOUT
            cost, c, sv, wv, nlev, _ = lab
            price = prices.of(cost, c, sv, wv) + prices.const
            slack = cap - price - base
            if slack < 0:
                continue
            need = job.need(wv) if wv else 0.0
            for _, s in choices.upto(d, base + slack):
                e = d | s
                room = cap - price - f0[e]
                rest_cost = mincost[e]
                for lvp, m, pc, ps, pw, hb in psplits(s):
                    if lvp > room:
                        break  # the splits come cheapest (priced) first
                    cost2 = cost + pc
                    sv2 = tuple(map(add, sv, ps)) if ps else sv
                    if any(map(gt, sv2, budget)):  # a K0 over its bound breaks it at once
                        continue
                    if pw:
                        wv2 = tuple(map(add, wv, pw))
                        need2 = job.need(wv2)
                    else:
                        wv2, need2 = wv, need
                    if wv2 and cost2 + rest_cost + need2 * inv_t > cap:
                        continue
                    _add(labels.setdefault(e, []),
                         (cost2, c + m, sv2, wv2, nlev + 1, (lab, s, hb)))
    return best


def _dive(job: Job, f0: dict[int, float], choices: Choices,
          splits: Callable[[int], list[tuple]]
          ) -> tuple[float | None, tuple[bool, ...], tuple[bool, ...]]:
    """The backward optimum's own plan, scored with the metrics (None if it breaks a summed
    one), and which average metrics need a pause and which summed ones it breaks."""
    d, cost, c = 0, 0.0, 0.0
    sv = [0.0] * len(job.summed)
    wv = [0.0] * len(job.average)
    while d != job.full:
        s = choices.first(d)
        h, r, pc, ps, pw, _ = min(splits(s), key=lambda p: (p[2] + max(p[0], p[1]) * job.inv_t,
                                                           p[5]))
        cost, c, d = cost + pc, c + max(h, r), d | s
        sv = [x + y for x, y in zip(sv, ps, strict=True)]
        wv = [x + y for x, y in zip(wv, pw, strict=True)]
    paused = tuple((st.t_e * st.k0 + x) / bound - st.t_m > c + _EPS
                   for (st, bound), x in zip(job.need_terms, wv, strict=True))
    broken = tuple(x > b + _EPS for x, b in zip(sv, job.budget, strict=True))
    if any(broken):
        return None, paused, broken
    return cost + max(c, job.need(tuple(wv))) * job.inv_t, paused, broken


def _staircase(points: list[tuple]) -> list[tuple]:
    """The points (cost, h, r, ...) that no other point beats in all three, by cost then h."""
    points.sort()
    keep: list[tuple] = []
    hs: list[float] = []  # the (h, r) frontier of the points kept so far: h up, r down
    rs: list[float] = []
    for p in points:
        h, r = p[1], p[2]
        k = bisect.bisect_right(hs, h + _EPS)
        if k and rs[k - 1] <= r + _EPS:
            continue  # an earlier (cheaper) point has h and r no larger
        keep.append(p)
        j = k
        while j < len(hs) and rs[j] >= r - _EPS:
            j += 1
        hs[k:j] = [h]
        rs[k:j] = [r]
    return keep


def _cap(objective: float) -> float:
    return objective + _TOL * max(1.0, abs(objective))


def _add(bucket: list[tuple], lab: tuple) -> None:
    """Keep `lab` unless a label of the same ideal is at least as good in every coordinate."""
    cost, c, sv, wv, nlev = lab[:5]
    for q in bucket:
        if (q[0] <= cost and q[1] <= c and q[4] <= nlev and all(map(le, q[2], sv))
                and all(map(le, q[3], wv))):
            return
    bucket[:] = [q for q in bucket if not (
        cost <= q[0] and c <= q[1] and nlev <= q[4] and all(map(le, sv, q[2]))
        and all(map(le, wv, q[3])))]
    bucket.append(lab)


def _groups(job: Job, lab: tuple) -> Groups:
    levels = []
    while lab[5] is not None:
        parent, s, hb = lab[5]
        levels.append((tuple(t for k, t in enumerate(job.tasks) if s >> k & 1 and hb >> k & 1),
                       tuple(t for k, t in enumerate(job.tasks)
                             if s >> k & 1 and not hb >> k & 1)))
        lab = parent
    return levels[::-1]
