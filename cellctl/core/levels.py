"""How a level is numbered: one rule, applied in one place.

Inside the controller a level is an index from 0: the scheduler's l (`Execution.level`), the
plan's list of levels, the charts' `level`. Wherever a person or a wire sees a level — log
lines, journal records and the JSON of `sim --json` / `report`, the panel's display, the
service status, the reasons of answers and faults, validation messages — it is numbered from 1,
as in the paper. Every such place calls `level_number`; nothing else adds 1 to a level index.
"""

from __future__ import annotations


def level_number(index: int | None) -> int | None:
    """The level as people and wires number it (from 1); None stays None (no level yet)."""
    return None if index is None else index + 1
