"""The job's width (ideals.width) against a brute force, and what it spares the exact search."""

from __future__ import annotations

import itertools
import time

from hypothesis import HealthCheck, given, settings
from strategies import small_cells

from cellctl.core.assignment.ideals import Job, ideals, width
from cellctl.core.assignment.instance import Instance, build_instance
from cellctl.core.model import Agent
from cellctl.core.randomjobs import random_cell


def _largest_antichain(inst: Instance) -> int:
    """Every subset, largest first, until one has no two tasks joined by a chain of edges."""
    reach = {i: set() for i in inst.tasks}
    for _ in inst.tasks:  # closure by repetition: enough rounds for the longest chain
        for i, j in inst.edges:
            reach[i] |= {j} | reach[j]
    for size in range(len(inst.tasks), 0, -1):
        for sub in itertools.combinations(inst.tasks, size):
            if all(b not in reach[a] and a not in reach[b]
                   for a, b in itertools.combinations(sub, 2)):
                return size
    return 0


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(cell=small_cells(max_tasks=9))
def test_width_is_the_largest_antichain(cell) -> None:
    inst = build_instance(cell, "J", None)
    assert width(Job(inst)) == _largest_antichain(inst)


def test_a_hand_worked_width() -> None:
    """A -> B -> C beside D and E, both after A: {B, D, E} and {C, D, E} are the largest."""
    tasks = ("A", "B", "C", "D", "E")
    inst = Instance(job="J", tasks=tasks, time={(Agent.HUMAN, t): 1.0 for t in tasks},
                    cost={(Agent.HUMAN, t): 0.0 for t in tasks}, load={},
                    edges=(("A", "B"), ("B", "C"), ("A", "D"), ("A", "E")))
    assert width(Job(inst)) == 3


def test_a_job_too_wide_for_the_search_is_known_at_once() -> None:
    """random-40-0 has an antichain of 17 tasks: 3^17 level choices, over the search's limit,
    so the ideals are not enumerated; below that width they are as before."""
    job = Job(build_instance(random_cell(40, 0), "R40-0", None))
    assert width(job) == 17
    assert ideals(job, time.perf_counter() + 60) is None
    small = Job(build_instance(random_cell(20, 0), "R20-0", None))
    assert width(small) == 10 and ideals(small, time.perf_counter() + 60) is not None
