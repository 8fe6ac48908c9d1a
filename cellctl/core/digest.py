"""A cell's digest: what a plan depends on, hashed, so a journal continues only the cell it
was written for and the plant can tell which cell file a controller runs (DESIGN §8)."""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict

from cellctl.core.model import Cell


def cell_digest(cell: Cell) -> str:
    """What a plan depends on, hashed: a journal continues only the cell it was written for."""
    body = {
        "name": cell.name,
        "tasks": {n: asdict(t) for n, t in cell.tasks.items()},
        "jobs": {n: list(j.tasks) for n, j in cell.jobs.items()},
        "shift": list(cell.shift),
        "metrics": [asdict(m) for m in cell.metrics],
    }
    text = json.dumps(body, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]
