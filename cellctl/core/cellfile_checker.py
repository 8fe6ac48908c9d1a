"""The cell file's value checks: each names its key path and what it got.

One Checker collects every problem of a file (DESIGN §4: all problems reported, nothing
returned from an invalid file); the cell file's sections, its hardware sections and the
scenario files all check their values through it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from cellctl.core.errors import Problem

FLOAT_EXACT = 2**53


class Checker:
    """The problems found so far, and the typed reads that add to them."""

    def __init__(self) -> None:
        self.problems: list[Problem] = []

    def bad(self, key: str, message: str) -> None:
        self.problems.append(Problem(key, message))

    def keys(self, table: Mapping[str, Any], allowed: set[str], where: str) -> None:
        for k in table:
            if k not in allowed:
                path = f"{where}.{k}" if where else k
                self.bad(path, f"unknown key (allowed: {', '.join(sorted(allowed))})")

    def table(self, value: Any, key: str) -> Mapping[str, Any]:
        if not isinstance(value, Mapping):
            self.bad(key, f"must be a table, got {show(value)}")
            return {}
        return value

    def number(
        self, table: Mapping[str, Any], name: str, where: str, *, default: float | None = None,
        positive: bool = False, nonnegative: bool = False, required: bool = False,
        lo: float | None = None, hi: float | None = None,
    ) -> float | None:
        """A finite number (an integer only where a float holds it exactly), in range."""
        key = f"{where}.{name}" if where else name
        if name not in table:
            if required:
                self.bad(key, "missing")
            return default
        v = table[name]
        if isinstance(v, bool) or not isinstance(v, int | float):
            self.bad(key, f"must be a number, got {show(v)}")
            return default
        if isinstance(v, int) and abs(v) > FLOAT_EXACT:
            self.bad(key, f"must be a number a float holds exactly (|n| <= 2**53), got an "
                     f"integer of {len(str(abs(v)))} digits")
            return default
        if not math.isfinite(v):
            self.bad(key, f"must be a finite number, got {v}")
            return default
        if positive and not v > 0:
            self.bad(key, f"must be > 0, got {v}")
            return default
        if nonnegative and v < 0:
            self.bad(key, f"must be >= 0, got {v}")
            return default
        if (lo is not None and v < lo) or (hi is not None and v > hi):
            self.bad(key, f"must be {_g(lo)}..{_g(hi)}, got {v}")
            return default
        return float(v)

    def integer(self, table: Mapping[str, Any], name: str, where: str, lo: int, hi: int
                ) -> int | None:
        key = f"{where}.{name}" if where else name
        if name not in table:
            return None
        v = table[name]
        if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
            self.bad(key, f"must be an integer {lo}..{hi}, got {_short(v)}")
            return None
        return v

    def program_number(self, table: Mapping[str, Any], name: str, where: str) -> int | None:
        """A number on the wire (a robot program, a task's panel number): 1..65535."""
        v = table[name]
        if isinstance(v, bool) or not isinstance(v, int) or not 0 < v <= 65535:
            self.bad(f"{where}.{name}", f"must be an integer 1..65535, got {show(v)}")
            return None
        return v

    def string(self, table: Mapping[str, Any], name: str, where: str, default: str | None,
               choices: tuple[str, ...] | None = None) -> str | None:
        key = f"{where}.{name}" if where else name
        if name not in table:
            return default
        v = table[name]
        if not isinstance(v, str):
            self.bad(key, f"must be a string, got {show(v)}")
            return default
        if choices is not None and v not in choices:
            self.bad(key, f"must be one of {', '.join(choices)}, got {v!r}")
            return default
        return v

    def names(self, table: Mapping[str, Any], name: str, where: str) -> list[str]:
        key = f"{where}.{name}"
        v = table.get(name, [])
        if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
            self.bad(key, f"must be a list of names, got {show(v)}")
            return []
        return v


def show(v: Any) -> str:
    """A value as a problem names it: its type and its (short) text."""
    return f"{type(v).__name__} {_short(v)}"


def _short(v: Any) -> str:
    """A value as the error shows it: a huge integer by its length, not its 400 digits."""
    if isinstance(v, int) and not isinstance(v, bool) and abs(v) > FLOAT_EXACT:
        return f"an integer of {len(str(abs(v)))} digits"
    text = repr(v)
    return text if len(text) <= 80 else text[:77] + "..."


def _g(v: float | None) -> str:
    return "" if v is None else f"{v:g}"
