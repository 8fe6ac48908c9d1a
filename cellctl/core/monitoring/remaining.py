"""Remaining-time estimators for the human's task in hand (DESIGN §3.6).

- nominal: the paper's (1 - progress) * t_H;
- rate: elapsed * (1 - progress) / progress — the task's own pace so far; below 5 % progress it
  falls back to nominal, since a rate from a few frames is noise;
- elapsed: t_H - elapsed, floored at 0 — the fallback with no stream or no template;
- weighted: a confidence-weighted switch between the two. The task's duration is estimated
  as the inverse-variance mean of the prior t_H · pace (the operator's pace on earlier tasks,
  1 without) and the rate's elapsed / progress, whose spread grows as progress shrinks
  (sd ∝ sqrt((1 - p) / p): an early progress error is amplified, and the pace so far says
  less about the pace to come the less of the task is done); remaining = (1 - p) · duration.
  Nominal at the start, the rate's late in the task; the prior's pace is 1.
- paced: weighted with the prior scaled by the operator's pace on the tasks they finished so
  far in the shift (`OperatorPace`): the best measured in `bench oedtw` and never worse than
  nominal on either family (DESIGN §9).
"""

from __future__ import annotations

import math

RATE_MIN_PROGRESS = 0.05
PRIOR_SD = 0.3  # the spread of a task's real duration around t_H · pace, relative
RATE_SD = 0.3  # the rate's duration spread at half progress, relative
METHODS = ("rate", "nominal", "weighted", "paced")
PACE_CLAMP = (0.5, 2.0)  # a pace outside this says more about a bad reading than the operator


def remaining_nominal(progress: float, nominal: float) -> float:
    return max(0.0, (1.0 - progress) * nominal)


def remaining_rate(progress: float, elapsed: float, nominal: float) -> float:
    if progress < RATE_MIN_PROGRESS:
        return remaining_nominal(progress, nominal)
    return max(0.0, elapsed * (1.0 - progress) / progress)


def remaining_weighted(progress: float, elapsed: float, nominal: float, pace: float = 1.0
                       ) -> float:
    """(1 - p) times the confidence-weighted duration of the prior and the rate."""
    prior = nominal * pace
    if progress < RATE_MIN_PROGRESS:
        return remaining_nominal(progress, prior)
    p = min(progress, 1.0)
    rate = elapsed / p
    var_prior = (PRIOR_SD * prior) ** 2
    var_rate = (RATE_SD * rate) ** 2 * (1.0 - p) / p
    w = var_prior / (var_prior + var_rate) if var_prior + var_rate > 0 else 1.0
    duration = w * rate + (1.0 - w) * prior
    return max(0.0, (1.0 - p) * duration) if math.isfinite(duration) else 0.0


def remaining_elapsed(elapsed: float, nominal: float) -> float:
    return max(0.0, nominal - elapsed)


class OperatorPace:
    """The operator's pace: the geometric mean of real / nominal over the tasks they finished.

    Fed by the scan when the human's task ends done (a withdrawn task says nothing about the
    pace); 1 before the first one."""

    def __init__(self) -> None:
        self._log_sum = 0.0
        self.count = 0

    def done(self, nominal: float, duration: float) -> None:
        if nominal > 0 and duration > 0 and math.isfinite(duration):
            lo, hi = PACE_CLAMP
            self._log_sum += math.log(min(hi, max(lo, duration / nominal)))
            self.count += 1

    @property
    def value(self) -> float:
        return math.exp(self._log_sum / self.count) if self.count else 1.0


def remaining(method: str, *, progress: float | None, elapsed: float, nominal: float,
              pace: float = 1.0) -> float:
    """Remaining time by the configured method (rate | nominal | weighted | paced); 'elapsed'
    without progress. `pace` is the operator's (`OperatorPace.value`), read by paced only."""
    if progress is None:
        return remaining_elapsed(elapsed, nominal)
    if method == "nominal":
        return remaining_nominal(progress, nominal)
    if method == "rate":
        return remaining_rate(progress, elapsed, nominal)
    if method == "weighted":
        return remaining_weighted(progress, elapsed, nominal)
    if method == "paced":
        return remaining_weighted(progress, elapsed, nominal, pace)
    raise ValueError(f"unknown remaining-time method {method!r} ({' | '.join(METHODS)})")
