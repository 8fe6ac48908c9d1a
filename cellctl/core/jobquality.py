"""Job quality across the shift (paper Sec. V, DESIGN §3.2): metric values and `updateJQ`.

The same formulas serve the plan (predicted values from nominal times and the planned c) and the
feedback after a job (values from what really happened), so the next job's MILP starts from the
truth: K_m0, t_e, t_m in a JobQualityState.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

from cellctl.core.model import Cell, JobQualityState, Metric, MetricKind, MetricState, Stretch


@dataclass(frozen=True)
class HumanWork:
    """One task the human did (or is planned to do) and how long it took (or is to take)."""

    task: str
    duration: float


def human_load(kind: MetricKind, work: Iterable[tuple[float, float]]) -> float:
    """A metric's load from the human's tasks, given as (t_Hi, k_im) pairs: sum k (summed),
    sum t*k (average)."""
    if kind == "summed":
        return sum(k for _, k in work)
    return sum(t * k for t, k in work)


def metric_formula(kind: MetricKind, state: MetricState, load: float, c: float) -> float:
    """K_m = K_m0 + load (summed), K_m,av = (t_e K_m0 + load) / (t_m + c) (average)."""
    if kind == "summed":
        return state.k0 + load
    den = state.t_m + c
    return (state.t_e * state.k0 + load) / den if den > 0 else 0.0


def least_cycle_time(state: MetricState, load: float, bound: float) -> float:
    """The c at which an average metric meets its bound: the paper's pause fills up to it."""
    return (state.t_e * state.k0 + load) / bound - state.t_m


def work_load(cell: Cell, metric: Metric, work: Iterable[HumanWork]) -> float:
    """`human_load` of the work the human really did (real durations)."""
    return human_load(metric.kind, ((w.duration, cell.tasks[w.task].load(metric.name))
                                    for w in work))


def update_state(cell: Cell, state: JobQualityState, work: Iterable[HumanWork], c: float
                 ) -> JobQualityState:
    """updateJQ: fold one finished job (real c, real durations) into the shift state.

    Whole shift (no window): average K0' = K_av over (t_m + c), t_e' = t_m' = t_m + c; summed
    K0' = K0 + sum k. With a window: each metric over the last `window_s` seconds of jobs
    (`over_window`), the state's own K0 over t_m standing for the time before the first job.
    """
    work = list(work)
    out: dict[str, MetricState] = {}
    recent: dict[str, tuple[Stretch, ...]] = {}
    for m in cell.metrics:
        s = state.get(m.name)
        load = work_load(cell, m, work)
        if m.window_s is not None:
            before = state.recent.get(m.name)
            if before is None:  # the first job folded: what the state held came before it
                before = ((s.t_m, s.t_e * s.k0 if m.kind == "average" else s.k0),) \
                    if s.t_m > 0 or s.k0 else ()
            out[m.name], recent[m.name] = over_window(m, before + ((c, load),))
            continue
        value = metric_formula(m.kind, s, load, c)
        t_e = s.t_e + c if m.kind == "summed" else s.t_m + c
        out[m.name] = MetricState(k0=value, t_e=t_e, t_m=s.t_m + c)
    return JobQualityState(metrics=out, recent=recent)


def metric_values(cell: Cell, state: JobQualityState) -> dict[str, float]:
    """Each metric's K0 in `state`: the job quality a job ends (or faults) with."""
    return {m.name: state.get(m.name).k0 for m in cell.metrics}


def over_window(metric: Metric, jobs: Sequence[Stretch]) -> tuple[MetricState, tuple[Stretch, ...]]:
    """A metric over its window from its jobs' (c, load), oldest first; and the jobs kept.

    The window holds the most recent jobs whose cycle times fit in it; the job that straddles
    its start counts in proportion to the part of it inside (its load spread evenly over its
    c). Summed: K0 = the loads inside; average: K0 = those loads over the time inside. Jobs
    wholly before the window are dropped: the window only slides forward.
    """
    window = metric.window_s if metric.window_s is not None else math.inf
    span = total = 0.0
    kept = 0
    for c, load in reversed(jobs):
        share = 1.0 if span + c <= window else max(0.0, (window - span) / c)
        total += share * load
        span += share * c
        kept += 1
        if share < 1.0:
            break
    k0 = total if metric.kind == "summed" else (total / span if span > 0 else 0.0)
    return MetricState(k0=k0, t_e=span, t_m=span), tuple(jobs[len(jobs) - kept:])


def initial_state(k0: Mapping[str, float] | None = None, elapsed: float = 0.0,
                  metrics: Iterable[str] = ()) -> JobQualityState:
    """The state `cellctl plan --k0 NAME=V --elapsed S` describes (t_e = t_m = S, DESIGN §3.1).

    Every metric named in `metrics` or `k0` gets the elapsed time; one with no K0 given starts
    from K0 = 0 over that time, so an average metric is not computed over c alone.
    """
    k0 = dict(k0 or {})
    names = list(dict.fromkeys([*metrics, *k0]))
    return JobQualityState(metrics={
        n: MetricState(k0=k0.get(n, 0.0), t_e=elapsed, t_m=elapsed) for n in names
    })


def metric_after(cell: Cell, state: JobQualityState, work: Sequence[HumanWork], c: float,
                 metric: Metric) -> float:
    """A metric's value over its time frame if the job ended at c (updateJQ's own value)."""
    return update_state(cell, state, work, c).get(metric.name).k0


def rest_need(cell: Cell, state: JobQualityState, work: Sequence[HumanWork],
              c: float) -> dict[str, float]:
    """Per average metric over its bound if the job ended now (at c): the least c at which
    it is within the bound (DESIGN §3.4, `rest = "real"`). Empty: no rest needed.

    Whole shift: the closed form `least_cycle_time` over the real loads. With a window the
    value at c' >= c is found by bisection (past the window it is load / c', falling)."""
    work = list(work)
    out: dict[str, float] = {}
    for m in cell.metrics:
        if m.kind != "average" or metric_after(cell, state, work, c, m) <= m.bound + 1e-9:
            continue
        load = work_load(cell, m, work)
        if m.window_s is None:
            out[m.name] = max(c, least_cycle_time(state.get(m.name), load, m.bound))
            continue
        lo, hi = c, max(c, m.window_s, load / m.bound) + 1.0
        for _ in range(60):
            mid = (lo + hi) / 2
            lo, hi = (lo, mid) if metric_after(cell, state, work, mid, m) <= m.bound else (mid, hi)
        out[m.name] = hi
    return out
