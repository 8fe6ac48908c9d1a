"""Job quality across the shift (paper Sec. V, DESIGN §3.2): metric values and `updateJQ`.

The same formulas serve the plan (predicted values from nominal times and the planned c) and the
feedback after a job (values from what really happened), so the next job's MILP starts from the
truth: K_m0, t_e, t_m in a JobQualityState.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass

from cellctl.core.model import Cell, JobQualityState, Metric, MetricKind, MetricState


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


def metric_value(metric: Metric, state: MetricState, cell: Cell, work: Iterable[HumanWork],
                 c: float) -> float:
    """K_m (summed) or K_m,av (average) after a job of cycle time c with the given human work."""
    return metric_formula(metric.kind, state, work_load(cell, metric, work), c)


@dataclass(frozen=True)
class JobRecord:
    """What one finished job contributed to each metric, for windowed metrics."""

    c: float
    load: Mapping[str, float]  # summed: sum k ; average: sum t*k


def update_state(cell: Cell, state: JobQualityState, work: Iterable[HumanWork], c: float
                 ) -> JobQualityState:
    """updateJQ for a whole-shift window: fold one finished job (real c, real durations) in.

    Average metrics: K0' = K_av over (t_m + c), t_e' = t_m' = t_m + c. Summed: K0' = K0 + sum k.
    """
    work = list(work)
    out = {}
    for m in cell.metrics:
        s = state.get(m.name)
        value = metric_value(m, s, cell, work, c)
        if m.kind == "summed":
            out[m.name] = MetricState(k0=value, t_e=s.t_e + c, t_m=s.t_m + c)
        else:
            out[m.name] = MetricState(k0=value, t_e=s.t_m + c, t_m=s.t_m + c)
    return JobQualityState(metrics=out)


def windowed_state(cell: Cell, history: Iterable[JobRecord]) -> JobQualityState:
    """The state from a shift's job history, each metric over its window (whole shift if None).

    A window keeps the most recent jobs whose cycle times fit in it; the job that straddles the
    window's start counts in proportion to the part of it inside the window.
    """
    history = list(history)
    out = {}
    for m in cell.metrics:
        span = 0.0
        total = 0.0
        for rec in reversed(history):
            share = 1.0
            if m.window_s is not None and span + rec.c > m.window_s:
                share = max(0.0, (m.window_s - span) / rec.c) if rec.c > 0 else 0.0
            total += share * rec.load.get(m.name, 0.0)
            span += share * rec.c
            if share < 1.0:
                break
        if m.kind == "summed":
            out[m.name] = MetricState(k0=total, t_e=span, t_m=span)
        else:
            out[m.name] = MetricState(k0=total / span if span > 0 else 0.0, t_e=span, t_m=span)
    return JobQualityState(metrics=out)


def job_record(cell: Cell, work: Iterable[HumanWork], c: float) -> JobRecord:
    work = list(work)
    return JobRecord(c=c, load={m.name: work_load(cell, m, work) for m in cell.metrics})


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
