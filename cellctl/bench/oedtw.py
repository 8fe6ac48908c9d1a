"""Bench part `oedtw` (DESIGN §9): OE-DTW update time and progress / remaining-time accuracy.

Accuracy is measured on executions of the simulated operator's motion model (offsets, moved via
points, hesitations, speed changes, 2 cm noise, dropped frames) with known true progress, for
the robust estimator the monitor uses and for plain asymmetric OE-DTW on raw frames, so the
gain stays visible. Remaining-time errors are fractions of the task's nominal time, averaged
over every frame of every execution, with progress from the monitor (which also bridges gaps in
the stream's timestamps).

The base family favours the rate-based estimate: executions last 0.8-1.6x nominal (slower on
average, which the nominal estimate cannot see) and templates move all the time (progress is
exact to ~0.5 %). The `_hard` remaining-time figures come from a family closer to assembly work:
both hands rest together now and then (progress is ambiguous there), more hesitations, a pace
that drifts across the task (tiring, warming up), 10 % dropped frames, and executions
0.8-1.4x nominal. There the rate estimate's
amplification of early progress errors (elapsed / progress) shows; `_early` / `_late` split
the errors at 30 % progress.

`known_duration` is no estimator but the floor under every one that works from the task's
progress: (1 - progress) times the execution's real duration, the error left by progress
errors and the pace changing inside the task. On the hard family it is ~0.05 of nominal; an
estimator reaches 0.08 there only if it knows the duration to ~10 % (sd) — the executions
spread 0.8-1.4x nominal, and the in-task rate (elapsed / progress) is no closer than nominal
until ~60 % progress (hands resting, the pace drifting), when little time is left to gain.

`weighted` is the confidence-weighted switch of remaining.py (`[monitoring] remaining =
"weighted"`); `paced` is the same with the prior scaled by the operator's pace on the earlier
executions of the family (the geometric mean of real / nominal), as a controller that learns
the operator's pace from finished tasks would have it.
"""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np

from cellctl.core.monitoring.oedtw import OpenEndDTW
from cellctl.core.monitoring.oedtw_monitor import OEDTWMonitor
from cellctl.core.monitoring.remaining import (
    OperatorPace,
    remaining,
    remaining_nominal,
    remaining_rate,
    remaining_weighted,
)
from sim_bus.human_motion import FRAME_RATE, Perturbation, execute, make_template

M = 900
DIM = 6
NOMINALS = (10.0, 15.0, 25.0, 30.0)
# The operator further off and the via points moved more: plain OE-DTW errs here about as much
# as DESIGN §9's anchor (~3.8 %), so the two figures can be compared.
HARD = replace(Perturbation(), offset=0.12, via=0.04)
# Assembly-like executions for the remaining-time estimators (hands resting, pace drifting).
ASSEMBLY = replace(Perturbation(), drop=0.10, pauses_per_min=6.0, drift=0.3)
ASSEMBLY_REST = 0.25
ASSEMBLY_SPEEDS = (0.8, 1.4)
EARLY = 0.3  # progress below which an error counts as early


def remaining_blend(progress: float, elapsed: float, nominal: float) -> float:
    """A candidate, measured here only: the task's duration estimated as the rate's
    elapsed / progress weighted by progress against the nominal time, i.e.
    (1 - p) (elapsed + (1 - p) t_H) — nominal at the start, the rate's by the end."""
    return max(0.0, (1.0 - progress) * (elapsed + (1.0 - progress) * nominal))


def update_us(m: int = M, n: int = 3000, seed: int = 0) -> float:
    """Median wall time of one update at M frames x 6 (robust estimator)."""
    rng = np.random.default_rng(seed)
    ref = np.cumsum(rng.normal(0.0, 0.01, size=(m, DIM)), axis=0)
    query = ref[np.minimum(np.arange(n) * m // n, m - 1)] + rng.normal(0.0, 0.02, (n, DIM))
    est = OpenEndDTW(ref)
    times = np.empty(n)
    clock = time.perf_counter
    for i, q in enumerate(query):
        t0 = clock()
        est.update(q)
        times[i] = clock() - t0
    return float(np.median(times) * 1e6)


def accuracy(n_exec: int = 40, seed: int = 0, perturbation: Perturbation | None = None,
             rest: float = 0.0, speeds: tuple[float, float] = (0.8, 1.6)
             ) -> dict[str, float]:
    """Mean absolute progress and remaining-time errors over a seeded family of executions."""
    rng = np.random.default_rng(seed)
    estimators = ("nominal", "rate", "blend", "weighted", "paced", "known")
    keys = ("plain", "robust", "monitor") + tuple(
        f"{e}{part}" for e in estimators for part in ("", "_early", "_late"))
    errs: dict[str, list[float]] = {k: [] for k in keys}
    pace = OperatorPace()  # real / nominal of the executions so far, as the controller keeps it
    for k in range(n_exec):
        nominal = float(rng.choice(NOMINALS))
        tpl = make_template(f"B{k}", nominal, seed=seed, rest=rest)
        ref = tpl.frames(FRAME_RATE)
        ex = execute(tpl, nominal * float(rng.uniform(*speeds)), seed=k,
                     perturbation=perturbation)
        for key, robust in (("plain", False), ("robust", True)):
            est = OpenEndDTW(ref, robust=robust)
            p = np.array([est.update(f) for f in ex.frames])
            errs[key].append(float(np.abs(p - ex.progress).mean()))
        mon = OEDTWMonitor({tpl.task: ref})
        mon.start(tpl.task, 0.0)
        p = np.array([mon.feed(f, t) for f, t in zip(ex.frames, ex.times, strict=True)])
        errs["monitor"].append(float(np.abs(p - ex.progress).mean()))
        true_left = ex.remaining()
        nom = np.array([remaining_nominal(x, nominal) for x in p])
        rate = np.array([remaining_rate(x, t, nominal) for x, t in zip(p, ex.times, strict=True)])
        blend = np.array([remaining_blend(x, t, nominal)
                          for x, t in zip(p, ex.times, strict=True)])
        weighted = np.array([remaining_weighted(x, t, nominal)
                             for x, t in zip(p, ex.times, strict=True)])
        paced = np.array([remaining("paced", progress=x, elapsed=t, nominal=nominal,
                                    pace=pace.value) for x, t in zip(p, ex.times, strict=True)])
        pace.done(nominal, ex.duration)
        known = (1.0 - p) * ex.duration  # not an estimator: the task's real duration known
        early = ex.progress < EARLY
        for name, r in (("nominal", nom), ("rate", rate), ("blend", blend),
                        ("weighted", weighted), ("paced", paced), ("known", known)):
            e = np.abs(r - true_left) / nominal
            errs[name].append(float(e.mean()))
            errs[f"{name}_early"].append(float(e[early].mean()))
            errs[f"{name}_late"].append(float(e[~early].mean()))
    return {k: float(np.mean(v)) for k, v in errs.items()}


def run(quick: bool = False) -> dict[str, float | int]:
    n = 10 if quick else 40
    acc = accuracy(n_exec=n)
    hard = accuracy(n_exec=n, seed=1, perturbation=HARD)
    work = accuracy(n_exec=n, seed=2, perturbation=ASSEMBLY, rest=ASSEMBLY_REST,
                    speeds=ASSEMBLY_SPEEDS)
    return {
        "m": M,
        "update_us_median": update_us(n=500 if quick else 3000),
        "progress_mae": acc["robust"],
        "progress_mae_plain": acc["plain"],
        "progress_mae_monitor": acc["monitor"],
        "remaining_mae_nominal": acc["nominal"],
        "remaining_mae_rate": acc["rate"],
        "remaining_mae_blend": acc["blend"],
        "remaining_mae_weighted": acc["weighted"],
        "remaining_mae_paced": acc["paced"],
        "progress_mae_hard": hard["robust"],
        "progress_mae_plain_hard": hard["plain"],
        "progress_mae_assembly": work["robust"],
        "remaining_mae_nominal_hard": work["nominal"],
        "remaining_mae_rate_hard": work["rate"],
        "remaining_mae_blend_hard": work["blend"],
        "remaining_mae_weighted_hard": work["weighted"],
        "remaining_mae_paced_hard": work["paced"],
        "remaining_mae_known_duration": acc["known"],
        "remaining_mae_known_duration_hard": work["known"],
        "remaining_mae_nominal_hard_early": work["nominal_early"],
        "remaining_mae_rate_hard_early": work["rate_early"],
        "remaining_mae_nominal_hard_late": work["nominal_late"],
        "remaining_mae_rate_hard_late": work["rate_late"],
        "remaining_mae_blend_hard_early": work["blend_early"],
        "remaining_mae_blend_hard_late": work["blend_late"],
    }
