"""A study's result (DESIGN §6 `study --json`) and its folder (`--out DIR`).

The paired shifts' records summed up per group and policy, each policy's verdict against the
§9 target, the durations fitted from journals when asked; the folder holds study.json, the
shifts as JSON lines and the charts.
"""

from __future__ import annotations

import json
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from cellctl.core.model import Cell
from cellctl.study.summary import aggregate, verdict


def study_result(cell: Cell, records: Sequence[dict[str, Any]], *, seed: int, shifts: int,
                 families: list[str], cells: list[str], policies: list[str],
                 period: float | None, durations: dict[str, Any] | None,
                 t0: float) -> dict[str, Any]:
    """The study's JSON: its choices, each group's summary, the verdicts (`off` is the
    baseline), the fitted durations (`durations`, when journals gave them); `elapsed_s` since
    `t0` (time.perf_counter)."""
    summary = aggregate(records, policies)
    verdicts = [verdict(summary, p) for p in policies if p != "off"]
    return {"cell": cell.name, "seed": seed, "shifts": shifts, "families": families,
            "cells": cells, "policies": policies,
            "scan_period_ms": period if period is not None else cell.scan_period_ms,
            "groups": summary, "target": verdicts,
            **({"durations": durations} if durations is not None else {}),
            "elapsed_s": round(time.perf_counter() - t0, 2)}


def write_study(out: Path, cell: Cell, result: dict[str, Any],
                records: Sequence[dict[str, Any]]) -> None:
    """study.json, shifts.jsonl (ordered by cell kind, family, index) and the charts."""
    from cellctl.report.study_charts import draw_fits, draw_study

    out.mkdir(parents=True, exist_ok=True)
    (out / "study.json").write_text(json.dumps(result, indent=2), encoding="utf-8")
    with (out / "shifts.jsonl").open("w", encoding="utf-8") as f:
        for r in sorted(records, key=lambda r: (r["kind"], r["family"], r["index"])):
            f.write(json.dumps(r) + "\n")
    draw_study(records, result["policies"], out, {m.name: m.bound for m in cell.metrics})
    fits = result.get("durations", {}).get("fits")
    if fits:
        draw_fits(fits, out / "study_fits.png")
