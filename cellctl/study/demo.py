"""The demo's study (`cellctl demo`): with and without rescheduling judged the study's way.

One pair of runs proves nothing, so the demo runs paired seeded virtual-time shifts of the
paper's cell with the humans slower than nominal, under no rescheduling, the paper's and the
best policy, and writes their records and chart into the demo's report.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from cellctl.study.runner import STUDY_SCAN_MS, default_jobs, run_units, units
from cellctl.study.summary import aggregate

DEMO_POLICIES = ("off", "paper", "fill+lookahead")
DEMO_FAMILY = "slow"


def paired_study(cell: Any, shifts: int, out: Path) -> dict[str, Any]:
    """Paired virtual-time shifts of the paper's cell, humans slower than nominal."""
    from cellctl.report.study_charts import draw_group

    todo = units(["cell"], shifts, 0, [DEMO_FAMILY], list(DEMO_POLICIES), STUDY_SCAN_MS)
    records = sorted(run_units(cell, todo, min(default_jobs(), 2)), key=lambda r: r["index"])
    with (out / "study_shifts.jsonl").open("w", encoding="utf-8") as f:
        for r in records:
            f.write(json.dumps(r) + "\n")
    draw_group(f"paper cell, humans slower ({DEMO_FAMILY})", records, DEMO_POLICIES,
               out / "reschedule.png")
    return {"family": DEMO_FAMILY, "shifts": shifts, "policies": list(DEMO_POLICIES),
            "scan_period_ms": STUDY_SCAN_MS, "groups": aggregate(records, DEMO_POLICIES)}
