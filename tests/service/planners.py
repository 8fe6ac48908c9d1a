"""Planners for the planning-worker tests (importable by the spawned worker)."""

from __future__ import annotations

import os
import time
from typing import Any


def dies(cell: Any, job: str, state: Any) -> Any:
    os._exit(3)


def hangs(cell: Any, job: str, state: Any) -> Any:
    time.sleep(60)


def waits_for(gate: str, cell: Any, job: str, state: Any) -> Any:
    """Solves only once the file `gate` exists: the test holds the solve as long as it likes."""
    from pathlib import Path

    from cellctl.runtime.service.planning import milp_or_error

    while not Path(gate).exists():
        time.sleep(0.01)
    return milp_or_error(cell, job, state)
