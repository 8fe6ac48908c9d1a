"""The study's numbers: distributions per policy and paired differences against "off".

Per group (cell kind × family) and policy: mean and p5/p50/p95 of makespan, human and robot
idle time and job quality (the worst metric's value over its bound at the shift's end); paired
against the baseline: the makespan difference (mean, p5/p50/p95), how many shifts got slower
and by how much, and the share of the gap (baseline − bound) the policy closes, summed over
the group's shifts (a shift already at its bound has no gap to close); `closed_order` is the
share of the gap to the order bound (the human's order kept, study_bound.py) — what a policy
that does not reorder the operator's work can reach; `closed_limit` the share of the gap to
the clairvoyant limit (study_limit.py). Job quality per policy: each metric at the jobs' ends
and over the shift, the share of jobs ending over a bound (`jobs_over_average`: average
metrics, the ones the rest keeps), the operator's work, rest and cost.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np

from cellctl.study.runner import BASELINE

SLOWER_EPS_S = 1e-3  # a difference below this is the scan's quantisation, not a loss
TARGET_CLOSED = 0.5  # DESIGN §9: the default policy closes half the gap on every family
TARGET_WORST = 0.02  # … and makes no shift more than 2 % longer than plain
QUANTUM_S = 0.1  # a gap per shift below this is the scan's quantisation (50 ms scans)


def _dist(xs: Sequence[float]) -> dict[str, float | None]:
    if not xs:
        return {"mean": None, "p5": None, "p50": None, "p95": None}
    a = np.asarray(xs, dtype=float)
    p5, p50, p95 = np.percentile(a, [5, 50, 95])
    return {"mean": round(float(a.mean()), 4), "p5": round(float(p5), 4),
            "p50": round(float(p50), 4), "p95": round(float(p95), 4)}


def aggregate(records: Iterable[dict[str, Any]], policies: Sequence[str]) -> dict[str, Any]:
    """The study's JSON: per group, per policy; records in any order."""
    groups: dict[str, list[dict[str, Any]]] = {}
    for r in records:
        groups.setdefault(f"{r['kind']}/{r['family']}", []).append(r)
    out: dict[str, Any] = {}
    for name in sorted(groups):
        recs = sorted(groups[name], key=lambda r: r["index"])
        ok = [r for r in recs if not r["runs"][BASELINE]["fault"]]
        gaps = [r["runs"][BASELINE]["makespan"] - r["bound"] for r in ok]
        order_gaps = [r["runs"][BASELINE]["makespan"] - r["order_bound"] for r in ok]
        limit_gaps = [r["runs"][BASELINE]["makespan"] - r["limit"] for r in ok
                      if r.get("limit") is not None]
        group: dict[str, Any] = {"shifts": len(recs), "baseline_faults": len(recs) - len(ok),
                                 "gap_s": _dist(gaps), "order_gap_s": _dist(order_gaps),
                                 "bound_s": _dist([r["bound"] for r in ok]),
                                 "limit_gap_s": _dist(limit_gaps),
                                 "limit_s": _dist([r["limit"] for r in ok
                                                   if r.get("limit") is not None]),
                                 "unproven_plans": sum(r.get("unproven", 0) for r in recs),
                                 "unproven_limits": sum(r.get("limit_unproven", 0)
                                                        for r in recs),
                                 # no messages, no robot failures: "no job over a bound"
                                 # applies (DESIGN §12; a swap may push a metric over)
                                 "clean": all(not r.get("scenario", {}).get("events")
                                              for r in recs),
                                 "policies": {}}
        for p in policies:
            group["policies"][p] = _policy(ok, p, sum(gaps), sum(order_gaps),
                                           sum(limit_gaps))
        group["lookahead"] = _lookahead(ok, policies)
        out[name] = group
    return out


def _share(gained: float, gap: float, shifts: int = 1) -> float | None:
    """gained / gap; None when the gap is within the scan's quantisation on every shift (a
    rest ends at the first scan after its need: nothing a policy could gain)."""
    return round(gained / gap, 4) if gap > QUANTUM_S * max(shifts, 1) else None


def _policy(recs: list[dict[str, Any]], p: str, total_gap: float, order_gap: float,
            limit_gap: float) -> dict[str, Any]:
    runs = [r["runs"][p] for r in recs]
    fine = [(r, x) for r, x in zip(recs, runs, strict=True) if not x["fault"]]
    diffs = [x["makespan"] - r["runs"][BASELINE]["makespan"] for r, x in fine]
    rel = [d / r["runs"][BASELINE]["makespan"] for d, (r, _) in zip(diffs, fine, strict=True)]
    gained = -sum(diffs)
    return {
        "faults": len(runs) - len(fine),
        "makespan_s": _dist([x["makespan"] for _, x in fine]),
        "idle_human_s": _dist([x["idle_human"] for _, x in fine]),
        "idle_robot_s": _dist([x["idle_robot"] for _, x in fine]),
        "quality": _dist([x["quality"] for _, x in fine if x["quality"] is not None]),
        "diff_s": _dist(diffs),
        "slower": sum(1 for d in diffs if d > SLOWER_EPS_S),
        "slower_2pct": sum(1 for x in rel if x > TARGET_WORST),
        "worst_pct": round(100.0 * max(rel), 3) if rel else None,
        "closed": _share(gained, total_gap, len(fine)),
        "closed_order": _share(gained, order_gap, len(fine)),
        "closed_limit": _share(gained, limit_gap, len(fine)),
        **_quality(fine),
    }


def _quality(fine: list[tuple[dict[str, Any], dict[str, Any]]]) -> dict[str, Any]:
    """Job quality (study_quality.py): each metric at each job's end and over the shift,
    the share of jobs ending over a bound, the operator's work, idle time and cost."""
    runs = [x for _, x in fine if "job_metrics" in x]
    jobs = sum(x["jobs"] for x in runs)
    names = list(runs[0]["shift_metrics"]) if runs else []
    return {
        "metrics": {n: {"job_end": _dist([v[n] for x in runs for v in x["job_metrics"]
                                          if v[n] is not None]),
                        "shift": _dist([x["shift_metrics"][n] for x in runs
                                        if x["shift_metrics"][n] is not None])}
                    for n in names},
        "jobs_over": round(sum(x["jobs_over"] for x in runs) / jobs, 4) if jobs else None,
        "jobs_over_average": (round(sum(x["jobs_over_average"] for x in runs) / jobs, 4)
                              if jobs else None),
        "work_human_s": _dist([x["work_human"] for x in runs]),
        "cost_human": _dist([x["cost_human"] for x in runs]),
        "rest_s": _dist([x["rest"] for x in runs]),
    }


def _lookahead(recs: list[dict[str, Any]], policies: Sequence[str]) -> dict[str, Any]:
    """The look-ahead's own gain: P+lookahead against P, paired, for each P run both ways."""
    out = {}
    for p in policies:
        base = "off" if p == BASELINE else p
        name = f"{base}+lookahead"
        if name not in policies or "+" in p:
            continue
        pairs = [(r["runs"][p], r["runs"][name]) for r in recs
                 if not r["runs"][p]["fault"] and not r["runs"][name]["fault"]]
        diffs = [b["makespan"] - a["makespan"] for a, b in pairs]
        out[p] = {"diff_s": _dist(diffs), "slower": sum(1 for d in diffs if d > SLOWER_EPS_S),
                  "faster": sum(1 for d in diffs if d < -SLOWER_EPS_S)}
    return out


def verdict(summary: dict[str, Any], policy: str) -> dict[str, Any]:
    """Does `policy` meet DESIGN §9's target on every group? With the groups that fail."""
    misses = []
    for name, g in summary.items():
        s = g["policies"].get(policy)
        if s is None:
            continue
        closed = s["closed"]
        limit = s.get("closed_limit")
        over = s.get("jobs_over_average") if g.get("clean", True) else None
        if ((closed is not None and closed < TARGET_CLOSED)
                or (limit is not None and limit < TARGET_CLOSED)
                or s["slower_2pct"] or s["faults"] or over):
            misses.append(name)
    return {"policy": policy, "meets_target": not misses, "misses": misses}


def table(summary: dict[str, Any]) -> str:
    """A plain-text table, one row per group and policy."""
    head = (f"{'group':<16} {'policy':<16} {'makespan mean':>13} {'p5':>8} {'p50':>8} "
            f"{'p95':>8} {'idle H':>7} {'idle R':>7} {'quality':>7} {'diff':>7} "
            f"{'slower':>6} {'worst%':>7} {'closed':>7} {'order':>6} {'limit':>6} "
            f"{'over':>5} {'workH':>7} {'costH':>6}")
    lines = [head, "-" * len(head)]
    for name, g in summary.items():
        gap = g["gap_s"]["mean"]
        og = g["order_gap_s"]["mean"]
        lines.append(f"{name}: {g['shifts']} shifts, mean gap to the bound "
                     f"{gap if gap is not None else float('nan'):.2f} s, to the order bound "
                     f"{og if og is not None else float('nan'):.2f} s, to the clairvoyant limit "
                     f"{_num(g['limit_gap_s']['mean'])} s")
        for p, s in g["policies"].items():
            m = s["makespan_s"]
            closed = "-" if s["closed"] is None else f"{100 * s['closed']:.0f}%"
            order = "-" if s["closed_order"] is None else f"{100 * s['closed_order']:.0f}%"
            limit = _pct(s.get("closed_limit"))
            over = _pct(s.get("jobs_over_average"))
            lines.append(
                f"{'':<16} {p:<16} {m['mean']:>13.2f} {m['p5']:>8.2f} {m['p50']:>8.2f} "
                f"{m['p95']:>8.2f} {s['idle_human_s']['mean']:>7.2f} "
                f"{s['idle_robot_s']['mean']:>7.2f} {_num(s['quality']['mean']):>7} "
                f"{s['diff_s']['mean']:>7.2f} {s['slower']:>6} {_num(s['worst_pct']):>7} "
                f"{closed:>7} {order:>6} {limit:>6} {over:>5} "
                f"{_num(s['work_human_s']['mean']):>7} {_num(s['cost_human']['mean']):>6}"
                + (f"  faults {s['faults']}" if s["faults"] else ""))
        for p, s in g["policies"].items():
            lines.append(f"{'':<16} {p:<16} at the jobs' ends (mean/p95): " + ", ".join(
                f"{n} {_num(q['job_end']['mean'])}/{_num(q['job_end']['p95'])}"
                for n, q in s["metrics"].items()))
    return "\n".join(lines)


def _pct(x: float | None) -> str:
    return "-" if x is None else f"{100 * x:.0f}%"


def _num(x: float | None) -> str:
    return "-" if x is None else f"{x:.3g}"
