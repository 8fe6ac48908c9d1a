"""A plan's assignment in the two shapes the planner works in.

`Chosen` is the MILP's: the (agent, task, level) triples set to 1. `Groups` is the score's and
the polish's: per level, in level order, the human's and the robot's tasks in job order.
`level_groups` turns the first into the second (the MILP, the start, the study's node-limited
solve all read their answer back through it).
"""

from __future__ import annotations

from cellctl.core.assignment.instance import Instance
from cellctl.core.model import Agent

Chosen = set[tuple[Agent, str, int]]
Groups = list[tuple[tuple[str, ...], tuple[str, ...]]]


def level_groups(inst: Instance, chosen: Chosen) -> Groups:
    """The chosen (agent, task, level) triples as (human, robot) task tuples per level."""
    levels_of: dict[int, list[tuple[Agent, str]]] = {}
    for a, i, lv in chosen:
        levels_of.setdefault(lv, []).append((a, i))
    pos = {t: k for k, t in enumerate(inst.tasks)}
    groups = []
    for lv in sorted(levels_of):
        items = sorted(levels_of[lv], key=lambda ai: pos[ai[1]])
        groups.append((tuple(i for a, i in items if a is Agent.HUMAN),
                       tuple(i for a, i in items if a is Agent.ROBOT)))
    return groups
