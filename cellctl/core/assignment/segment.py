"""Segments: a big job's plan re-planned a few dozen tasks at a time, until the deadline.

The re-planning over a band of ideals (leveling.py) and the exact search over all of them hold
62 tasks (numpy's int64 masks), and on a big job the windows (window.py) alone stop in a local
optimum with time left (measured: a sparse 100-task job returned after 0.8 s of 2 s). But the
tasks of consecutive levels form a job of their own (window.window_instance: the rest's loads
and cycle time carried in), so a segment of up to SEGMENT_SIZES tasks gets the whole polish of
a small job — exact search, band re-planning, windows — and is put back when it improves. The
segments slide by half their size; passes with other sizes and offsets follow while one pass
improves or the deadline is not there. The order is fixed, so the plan is the same on every
run of the same length.
"""

from __future__ import annotations

import time
from collections.abc import Callable

from cellctl.core.assignment.groups import Groups
from cellctl.core.assignment.instance import Instance
from cellctl.core.assignment.window import window_instance

SEGMENT_SIZES = (40, 56)  # tasks per segment, at most (a band's masks hold 62)
SEGMENT_S = 0.4  # one segment's polish, at most
SEGMENT_MIN_TASKS = 62  # jobs up to here are polished whole
_REL = 1e-9

Polisher = Callable[[Instance, Groups, float], Groups]
Scorer = Callable[[Instance, Groups], float | None]


def improve_by_segments(inst: Instance, groups: Groups, deadline: float, polish: Polisher,
                        objective_of: Scorer) -> Groups:
    """`groups` (a valid plan) with segments polished while a pass improves, until `deadline`.

    `polish(segment instance, its levels, deadline)` returns a valid plan of the segment;
    `objective_of` scores a plan (None: not valid).
    """
    groups = [g for g in groups if g[0] or g[1]]
    passes = [(size, shift) for size in SEGMENT_SIZES for shift in (0, size // 3, 2 * size // 3)]
    stale = 0
    k = 0
    while stale < len(passes) and time.perf_counter() < deadline:
        size, shift = passes[k % len(passes)]
        k += 1
        groups, better = _pass(inst, groups, deadline, polish, objective_of, size, shift)
        stale = 0 if better else stale + 1
    return groups


def _pass(inst: Instance, groups: Groups, deadline: float, polish: Polisher,
          objective_of: Scorer, size: int, shift: int) -> tuple[Groups, bool]:
    better = False
    a = _level_at(groups, shift)
    while a < len(groups) - 1 and time.perf_counter() < deadline:
        b, count = a, _count(groups[a])
        while b + 1 < len(groups) and count + _count(groups[b + 1]) <= size:
            b += 1
            count += _count(groups[b])
        if b > a:
            win = window_instance(inst, groups, a, b)
            current = objective_of(win, groups[a:b + 1])
            got = polish(win, groups[a:b + 1], min(deadline, time.perf_counter() + SEGMENT_S))
            value = objective_of(win, got)
            if current is not None and value is not None and (
                    value < current - _REL * max(1.0, abs(current))):
                got = [g for g in got if g[0] or g[1]]
                groups = groups[:a] + got + groups[b + 1:]
                b = a + len(got) - 1
                better = True
        a = max(a + 1, (a + b + 1) // 2)
    return groups, better


def _count(level: tuple[tuple[str, ...], tuple[str, ...]]) -> int:
    return len(level[0]) + len(level[1])


def _level_at(groups: Groups, tasks: int) -> int:
    """The first level after the first `tasks` tasks of the plan."""
    seen = 0
    for k, g in enumerate(groups):
        if seen >= tasks:
            return k
        seen += _count(g)
    return len(groups)
