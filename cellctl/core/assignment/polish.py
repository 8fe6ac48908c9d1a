"""A plan polished by large neighbourhoods that keep it valid and never raise its objective.

CBC proves a wide 20-task job in ~0.1 s from its optimum and needs ~6 s to find the optimum on
its own (random-20-4), and on 40-task jobs it ends its 2 s far from the plans it finds in 60 s.
So plans are polished, in turn while either improves:

- re-planning (leveling.py): every level and the split of every task without a job-quality
  load, exactly, the loaded tasks kept with their agents; over all the job's ideals when the
  exact search enumerated them, else over the ideals near the plan (a band, BAND_WIDTHS);
- windows (window.py): a few consecutive levels re-planned exactly, loaded tasks included.

The order is fixed, so the plan is the same on every run of the same length.
"""

from __future__ import annotations

import time

import numpy as np

from cellctl.core.assignment.exact import solve_exact
from cellctl.core.assignment.formulation import max_levels
from cellctl.core.assignment.groups import Chosen, Groups
from cellctl.core.assignment.ideals import Job
from cellctl.core.assignment.instance import Instance
from cellctl.core.assignment.leveling import band_ideals, level_masks, loaded, replan
from cellctl.core.assignment.local_search import merge_unlinked
from cellctl.core.assignment.segment import SEGMENT_MIN_TASKS, improve_by_segments
from cellctl.core.assignment.start import order_identical
from cellctl.core.assignment.window import improve_by_windows
from cellctl.core.model import Agent
from cellctl.core.score import evaluate, within_bounds

BAND_WIDTHS = (10, 8, 6)  # the band's width, the widest whose level choices fit ...
BAND_MAX_CHOICES = 1_000_000  # ... in this many (measured ~0.05 s a pass at 300 000, 40 tasks)
TIME_WEIGHTS = (1.0, 0.6, 0.3)  # c's weight in the re-planning, lower while the plan pauses
SEGMENT_EXACT_SHARE = 0.5  # of a segment's time: the exact search's, then the polish's
_REL = 1e-9


def polish(inst: Instance, groups: Groups, deadline: float,
           ideals: tuple[list[int], dict[int, int]] | None = None,
           job: Job | None = None, *, replanning: bool = True, windows: bool = True) -> Groups:
    """`groups` (a valid plan) re-planned and re-planned by windows until neither improves;
    `ideals` (with `job`, their bit masks): all the job's, when known. `replanning` and
    `windows` choose the steps (for the bench's alternatives)."""
    best = _objective(inst, groups)
    if best is None or not inst.tasks:
        return groups
    big = len(inst.tasks) > SEGMENT_MIN_TASKS  # no band here: segments of it instead
    if big:  # numbered ideals (numbered.py) serve the exact search, not the levels
        job, ideals, keep, masks = None, None, 0, None
    else:
        job = job or Job(inst)
        keep = loaded(job)
        # over all the job's ideals the levels do not depend on the plan: priced once
        masks = None if ideals is None else level_masks(job, *ideals, False)

    def replanned(g: Groups) -> Groups | None:
        return _replan(inst, job, ideals, g, keep, deadline, masks)

    def by_windows(g: Groups) -> Groups:
        return improve_by_windows(inst, g, deadline, lambda w, h: evaluate(w, h)[1])

    def by_segments(g: Groups) -> Groups:
        return improve_by_segments(inst, g, deadline, _segment, _objective)

    steps = [step for step, on in ((replanned, replanning and not big), (by_windows, windows),
                                   (by_segments, big and (replanning or windows))) if on]
    stale = 0  # steps in a row that did not improve
    k = 0
    while steps and stale < len(steps) and time.perf_counter() < deadline:
        got = steps[k % len(steps)](groups)
        k += 1
        value = None if got is None else _objective(inst, got)
        if value is not None and value < best - _REL * max(1.0, abs(best)):
            groups, best, stale = got, value, 1 if len(steps) > 1 else 0
        else:
            stale += 1
    return groups


def _replan(inst: Instance, job: Job, ideals: tuple[list[int], dict[int, int]] | None,
            groups: Groups, keep: int, deadline: float,
            masks: np.ndarray | None = None) -> Groups | None:
    """The best re-planning of `groups` over the time weights, or None; `masks`: the levels
    over `ideals` when they are all the job's (level_masks)."""
    band = ideals is None
    if band:
        for width in BAND_WIDTHS:
            ideals = band_ideals(job, groups, width, deadline, BAND_MAX_CHOICES)
            if ideals is not None:
                break
        else:
            return None
    if band or masks is None:
        masks = level_masks(job, *ideals, band)
    best: tuple[float, Groups] | None = None
    for weight in TIME_WEIGHTS if job.average else TIME_WEIGHTS[:1]:
        got = replan(job, *ideals, groups, keep, deadline, band=band, time_weight=weight,
                     levels=masks)
        if got is None:
            break
        levels, objective, metrics = evaluate(inst, got)
        if within_bounds(metrics) and (best is None or objective < best[0]):
            best = (objective, got)
        nominal = evaluate(inst, got, pause=False)[0]
        if sum(lv.cycle_time for lv in levels) <= sum(lv.cycle_time for lv in nominal) + 1e-9:
            break  # no pause: a lower weight on c would only lengthen it
    return None if best is None else best[1]


def _segment(inst: Instance, groups: Groups, deadline: float) -> Groups:
    """A segment (segment.py) polished as a job of its own: proven by the exact search when it
    can, else polished from the exact search's ideals (or a band of them)."""
    now = time.perf_counter()
    value = _objective(inst, groups)
    ex = solve_exact(inst, value, now + SEGMENT_EXACT_SHARE * (deadline - now))
    if ex.proven and ex.groups is not None:
        return ex.groups
    return polish(inst, groups, deadline, ex.ideals, ex.job)


def as_start(inst: Instance, groups: Groups) -> Chosen | None:
    """A plan as the MILP's start: levels linked, within its level count, identical tasks in
    order (the strong formulation's constraints); None when it does not fit."""
    sol = {t: (a, lv) for lv, (h, r) in enumerate(groups, start=1)
           for a, ts in ((Agent.HUMAN, h), (Agent.ROBOT, r)) for t in ts}
    sol = merge_unlinked(inst, sol)
    if max(lv for _, lv in sol.values()) > max_levels(inst):
        return None
    return order_identical(inst, {(a, i, lv) for i, (a, lv) in sol.items()})


def _objective(inst: Instance, groups: Groups) -> float | None:
    _, objective, metrics = evaluate(inst, groups)
    return objective if within_bounds(metrics) else None
