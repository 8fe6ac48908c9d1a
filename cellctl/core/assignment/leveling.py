"""Re-planning a plan exactly with the agents of some of its tasks kept: its levels and the rest.

With the agent fixed for every task that carries a job-quality load, the human's loads are
fixed too, so the metrics no longer constrain the rest: the best levels and the best split of
the other tasks are the metric-free shortest path through the job's ideals (ideals.py), one
numpy pass. (Exactly the best while no average metric's pause is over c; with one, c weighs
less in the objective, which `time_weight` lets the caller try.) The local search and the
windows (window.py) move a task, or the tasks of a few consecutive levels, at a time and miss
re-orderings across the whole job: on random-20-4, CBC and the windows both stop at 12.81 with
the optimum's split of the loaded tasks, whose re-planning gives the optimum 12.73 (CBC then
proves it in ~0.1 s instead of ~6 s).
"""

from __future__ import annotations

import copy
import dataclasses
import itertools
import time

import numpy as np

from cellctl.core.assignment.groups import Groups
from cellctl.core.assignment.ideals import (
    Job,
    Prices,
    Table,
    antichains,
    bit_rows,
    level_costs,
    shortest,
    subsets,
)

LEVEL_TIE = 1e-9  # per level: among plans as good as each other, the one with fewest levels


def loaded(job: Job) -> int:
    """The mask of the tasks whose human option carries a load of some metric."""
    out = 0
    for k, opts in enumerate(job.options):
        if any(hb and (any(sv) or any(wv)) for *_, sv, wv, hb in opts):
            out |= 1 << k
    return out


def replan(job: Job, order: list[int], avail: dict[int, int], groups: Groups, keep: int,
           deadline: float, band: bool = False, time_weight: float = 1.0,
           levels: np.ndarray | None = None) -> Groups | None:
    """The best plan, metrics aside, that keeps every task of `keep` (a mask) with its agent in
    `groups`, over the ideals `order` (all the job's, or with `band` those of band_ideals);
    None at `deadline`. Equal plans tie-break on fewer levels, then on mask order.

    The least costs + `time_weight` c / t_Amax: below 1 when an average metric's pause (fixed
    with the loaded tasks) is over c, where a shorter c no longer pays. `levels`: what
    level_masks gives for these ideals, when the caller has it already."""
    human_tasks = {t for h, _ in groups for t in h}
    fixed = copy.copy(job)
    fixed.options = [[o for o in opts if not keep >> k & 1
                      or bool(o[5]) == (job.tasks[k] in human_tasks)]
                     for k, opts in enumerate(job.options)]
    prices = Prices.make(fixed, (0.0,) * len(job.average), (0.0,) * len(job.summed))
    prices = dataclasses.replace(prices, time_w=time_weight * prices.time_w)
    if levels is None:
        levels = level_masks(job, order, avail, band)
    costs = level_costs(fixed, levels, prices, deadline=deadline)
    if costs is None:
        return None
    g = Table(levels, costs + LEVEL_TIE, len(job.tasks))
    first: dict[int, int] = {}
    if shortest(fixed, order, avail, g, deadline, best=first) is None:
        return None
    out: Groups = []
    d = 0
    while d != job.full:
        s = first[d]
        out.append(_best_split(fixed, s, prices.time_w))
        d |= s
    return out


def level_masks(job: Job, order: list[int], avail: dict[int, int], band: bool) -> np.ndarray:
    """Every level a plan over these ideals can have: over all the job's ideals the maximal
    tasks of one; over a band any subset of an ideal's available tasks (not every one is the
    maximal set of an ideal in the band)."""
    return _subsets(len(job.tasks), order, avail) if band else antichains(job, order)


def _subsets(n: int, order: list[int], avail: dict[int, int]) -> np.ndarray:
    """Every non-empty subset of an ideal's available tasks, once."""
    by_size: dict[int, list[int]] = {}
    for d in order:
        by_size.setdefault(avail[d].bit_count(), []).append(avail[d])
    parts = [subsets(bit_rows(np.array(sorted(set(a)), dtype=np.int64), n, k)).ravel()
             for k, a in by_size.items() if k]
    return np.unique(np.concatenate(parts)) if parts else np.zeros(0, dtype=np.int64)


def _best_split(job: Job, s: int, time_w: float) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """Level s's cheapest split (costs + time_w its cycle time), the first of equal ones."""
    ks = [k for k in range(len(job.tasks)) if s >> k & 1]
    best = None
    for combo in itertools.product(*(job.options[k] for k in ks)):
        h = sum(o[0] for o in combo)
        r = sum(o[1] for o in combo)
        value = sum(o[2] for o in combo) + max(h, r) * time_w
        if best is None or value < best[0] - 1e-12:
            best = (value, combo)
    combo = best[1]
    return (tuple(job.tasks[k] for k, o in zip(ks, combo, strict=True) if o[5]),
            tuple(job.tasks[k] for k, o in zip(ks, combo, strict=True) if not o[5]))


def band_ideals(job: Job, groups: Groups, width: int, deadline: float,
                max_choices: int) -> tuple[list[int], dict[int, int]] | None:
    """The ideals near a plan, with their available tasks as ideals.ideals gives them.

    With the tasks in the plan's order (level by level, job order within one), an ideal D is
    in the band when the tasks it holds after its longest prefix of that order all lie within
    `width` places of the prefix's end. A union of in-band ideals that extend the same D by a
    task each is in the band too, so the band is closed under the levels the shortest path
    (ideals.shortest) tries, once a task is available only where adding it keeps D in the band.
    The plan itself is in the band when no level has more than `width` tasks. None when its
    level choices are over `max_choices`, at `deadline`, or for jobs over 62 tasks (the masks
    are numpy int64 in the shortest path, as in ideals.ideals).
    """
    if len(job.tasks) > 62:
        return None
    index = {t: k for k, t in enumerate(job.tasks)}
    seq = [index[t] for h, r in groups for t in sorted(h + r, key=index.__getitem__)]
    near = [0] * (len(seq) + 1)  # near[a]: the tasks at places a .. a + width - 1
    for a in range(len(seq)):
        for k in seq[a:a + width]:
            near[a] |= 1 << k
    full = {0: job.available(0)}  # every available task
    lead = {0: 0}  # the length of the longest prefix of the order that the ideal holds
    avail: dict[int, int] = {}
    work = 0
    stack = [0]
    while stack:
        d = stack.pop()
        a = lead[d]
        while a < len(seq) and d >> seq[a] & 1:
            a += 1
        lead[d] = a
        ok = full[d] & near[a]
        avail[d] = ok
        work += 1 << ok.bit_count()
        if work > max_choices or (len(avail) % 1024 == 0 and time.perf_counter() > deadline):
            return None
        x = ok
        while x:
            b = x & -x
            x ^= b
            e = d | b
            if e not in full:
                full[e] = job.grown(full[d], b, e)
                lead[e] = a
                stack.append(e)
    order = sorted(avail, key=lambda d: (d.bit_count(), d))
    return order, avail
