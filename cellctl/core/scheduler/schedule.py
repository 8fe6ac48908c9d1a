"""S_H, S_R: the part of the nominal schedule still to be started, per agent and level.

The schedule only holds tasks not yet started; the task an agent has in hand and the finished
tasks live in the execution state. Every operation returns a new Schedule (frozen tuples), so a
caller can keep the previous one to compare or log.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

from cellctl.core.model import Agent, Cell, Plan

Levels = tuple[tuple[str, ...], ...]
Preds = Mapping[str, frozenset[str]]


@dataclass(frozen=True)
class Schedule:
    """The remaining S_H(l), S_R(l) for l = 0..L-1 (both agents have the same L)."""

    human: Levels
    robot: Levels

    @property
    def n_levels(self) -> int:
        return len(self.human)

    def of(self, agent: Agent) -> Levels:
        return self.human if agent is Agent.HUMAN else self.robot

    def level(self, agent: Agent, level: int) -> tuple[str, ...]:
        lv = self.of(agent)
        return lv[level] if 0 <= level < len(lv) else ()

    def with_levels(self, agent: Agent, levels: Levels) -> Schedule:
        if agent is Agent.HUMAN:
            return Schedule(human=levels, robot=self.robot)
        return Schedule(human=self.human, robot=levels)

    def with_level(self, agent: Agent, level: int, tasks: Sequence[str]) -> Schedule:
        lv = list(self.of(agent))
        lv[level] = tuple(tasks)
        return self.with_levels(agent, tuple(lv))

    def find(self, task: str) -> tuple[Agent, int, int] | None:
        """Where `task` waits: (agent, level, position), or None if it is not waiting."""
        for agent in (Agent.HUMAN, Agent.ROBOT):
            for li, lv in enumerate(self.of(agent)):
                if task in lv:
                    return agent, li, lv.index(task)
        return None

    def tasks(self) -> list[str]:
        return [t for lv in self.human + self.robot for t in lv]


def from_plan(plan: Plan) -> Schedule:
    """The nominal schedule of a plan (empty levels are dropped by the planner)."""
    return Schedule(human=tuple(tuple(lv.human) for lv in plan.levels),
                    robot=tuple(tuple(lv.robot) for lv in plan.levels))


def from_lists(human: Iterable[Iterable[str]], robot: Iterable[Iterable[str]]) -> Schedule:
    """A schedule written out by hand, e.g. the paper's S_H={[7,8,5],[9]}; pads to equal L."""
    h = [tuple(x) for x in human]
    r = [tuple(x) for x in robot]
    n = max(len(h), len(r))
    h += [()] * (n - len(h))
    r += [()] * (n - len(r))
    return Schedule(human=tuple(h), robot=tuple(r))


def precedences(cell: Cell, job: str) -> dict[str, frozenset[str]]:
    """Each job task's predecessors inside the job (a job ignores the ones it lacks)."""
    return {t: frozenset(p) for t, p in cell.predecessors(job).items()}


def next_task(s: Schedule, agent: Agent, level: int) -> tuple[str | None, Schedule]:
    """The paper's `next(T, S(l))`: the agent's next task in the level (popped), or None."""
    lv = s.level(agent, level)
    if not lv:
        return None, s
    return lv[0], s.with_level(agent, level, lv[1:])


def peek(s: Schedule, agent: Agent, level: int) -> str | None:
    lv = s.level(agent, level)
    return lv[0] if lv else None


def remove(s: Schedule, task: str) -> Schedule:
    """`delete(T, S)`: drop a waiting task from whichever agent and level holds it."""
    where = s.find(task)
    if where is None:
        return s
    agent, li, _ = where
    return s.with_level(agent, li, tuple(t for t in s.level(agent, li) if t != task))


def push_front(s: Schedule, agent: Agent, level: int, task: str) -> Schedule:
    """`push(T, S)` for the human: T becomes the agent's next task in the level."""
    return s.with_level(agent, level, (task,) + s.level(agent, level))


def append(s: Schedule, agent: Agent, level: int, tasks: Sequence[str]) -> Schedule:
    """Join tasks to the end of the agent's level, order kept (delegate, Reschedule)."""
    return s.with_level(agent, level, s.level(agent, level) + tuple(tasks))


def join_level(s: Schedule, agent: Agent, level: int, task: str, preds: Preds) -> Schedule:
    """Join a task to the agent's level: at its end, or just before the first task there
    that needs it (one taken ahead of a later level, or put there by the default policy's
    orders), so that the task does not queue behind work that waits for it."""
    lv = s.level(agent, level)
    at = next((k for k, t in enumerate(lv) if task in preds.get(t, frozenset())), len(lv))
    return s.with_level(agent, level, lv[:at] + (task,) + lv[at:])


def blocked_task(s: Schedule, level: int, preds: Preds, finished: frozenset[str],
                 in_hand: Iterable[str]) -> str | None:
    """The first task the schedule could never start, or None if it can run to the end.

    Simulates the level loop with the barrier: in-hand tasks finish, then within each level
    either agent may start its next task once its predecessors are finished. A task left over
    would wait forever (a deadlock, or a predecessor behind the barrier): messages that lead to
    such a schedule are refused as "not allowed now".
    """
    done = set(finished)
    done.update(in_hand)
    for li in range(level, s.n_levels):
        queues = [list(s.level(Agent.HUMAN, li)), list(s.level(Agent.ROBOT, li))]
        moved = True
        while moved:
            moved = False
            for q in queues:
                while q and preds.get(q[0], frozenset()) <= done:
                    done.add(q.pop(0))
                    moved = True
        for q in queues:
            if q:
                return q[0]
    return None
