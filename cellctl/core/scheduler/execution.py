"""The Dynamic Scheduler's state for one job, and what it asks the agents to do.

`Execution` is what Alg. 1 keeps between scans: the remaining schedule, the level l, the tasks
in hand T_H, T_R, the finished tasks. Actions are plain data the cell statechart turns into
directives for the agent charts; nothing here touches a clock or a device.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from enum import IntEnum

from cellctl.core.model import Agent, Cell
from cellctl.core.scheduler.schedule import Preds, Schedule, precedences


class ReplyCode(IntEnum):
    """The answer's code, in the panel's vocabulary (DESIGN §7.2, byte 4 of the reply frame):
    the core may not import the driver's `ReplyResult`, so the two enums carry the same names
    and values and the panel boundary (runtime/ports/bus_world.py) maps one to the other by name."""

    ACCEPTED = 0
    UNKNOWN_TASK = 1
    AGENT_NOT_ABLE = 2
    NOT_ALLOWED_NOW = 3
    DUPLICATE = 4
    NO_ANSWER = 5  # the panel's own answer to a press not answered in time (never the core's)


@dataclass(frozen=True)
class Message:
    """A message M_H or M_R. Human: done | delegate | reassign; robot: done | delegate.

    task None is the panel's implicit task: DONE/DELEGATE the human's task in hand, REASSIGN
    the robot's task in hand. A robot delegate carries why (fail / timeout / the fault code).
    """

    source: Agent
    kind: str
    task: str | None = None
    time: float = 0.0
    why: str = ""
    via: str = ""  # the human's channel when not the panel: "screen" (DESIGN §12)


@dataclass(frozen=True)
class Context:
    """What the scheduler knows of the job: precedences, abilities, nominal times."""

    job: str
    tasks: frozenset[str]
    preds: Preds
    human_time: Mapping[str, float]
    robot_time: Mapping[str, float]
    known: frozenset[str] = frozenset()  # every task of the cell (unknown vs not in this job)

    def able(self, agent: Agent, task: str) -> bool:
        return task in (self.human_time if agent is Agent.HUMAN else self.robot_time)


def context(cell: Cell, job: str) -> Context:
    names = cell.jobs[job].tasks
    ht = {t: cell.tasks[t].time(Agent.HUMAN) for t in names if cell.tasks[t].able(Agent.HUMAN)}
    rt = {t: cell.tasks[t].time(Agent.ROBOT) for t in names if cell.tasks[t].able(Agent.ROBOT)}
    return Context(job=job, tasks=frozenset(names), preds=precedences(cell, job),
                   human_time=ht, robot_time=rt, known=frozenset(cell.tasks))


@dataclass(frozen=True)
class Execution:
    """Alg. 1's variables: S_H, S_R (still to start), l, T_H, T_R, and what is finished."""

    schedule: Schedule
    level: int = 0
    human: str | None = None
    robot: str | None = None
    finished: frozenset[str] = field(default_factory=frozenset)
    # Reschedule's moves into this level that the robot has not started yet, and the levels
    # they came from as they were before (so the next scan can undo them and decide again).
    pulled: tuple[str, ...] = ()
    origin: tuple[tuple[int, tuple[str, ...]], ...] = ()
    # robot tasks brought into this level by going ahead, and the level each came from
    ahead_from: tuple[tuple[str, int], ...] = ()
    # the state (level, schedule, finished, tasks in hand) the robot's critical task was last
    # looked for in without a move (critical.py: decided again only when one of them changes)
    decided: tuple[object, ...] = ()
    decided_orders: tuple[object, ...] = ()  # the same for both agents' orders (reorder.py)
    # the plan level each task waited in before the default's orders put it in this one
    plan_levels: tuple[tuple[str, int], ...] = ()

    def in_hand(self, agent: Agent) -> str | None:
        return self.human if agent is Agent.HUMAN else self.robot

    def holding(self, agent: Agent, task: str | None) -> Execution:
        return replace(self, human=task) if agent is Agent.HUMAN else replace(self, robot=task)

    def finish(self, agent: Agent, task: str) -> Execution:
        return replace(self.holding(agent, None), finished=self.finished | {task})

    @property
    def done(self) -> bool:
        """The job is over: past the last level."""
        return self.level >= self.schedule.n_levels

    def level_empty(self) -> bool:
        """Both agents have no task left in the level (the errata's `or`)."""
        return (self.human is None and self.robot is None
                and not self.schedule.level(Agent.HUMAN, self.level)
                and not self.schedule.level(Agent.ROBOT, self.level))

    def human_busy_in_level(self) -> bool:
        return self.human is not None or bool(self.schedule.level(Agent.HUMAN, self.level))


# Actions: what one scan of the scheduler asks for.
@dataclass(frozen=True)
class Assign:
    agent: Agent
    task: str
    level: int


@dataclass(frozen=True)
class Withdraw:
    """The human's task in hand is taken from them (delegated to the robot)."""

    task: str


@dataclass(frozen=True)
class AbortRobot:
    """Abort the robot's task in hand; the robot homes afterwards (T_home)."""

    task: str
    why: str


@dataclass(frozen=True)
class HomeRobot:
    why: str


@dataclass(frozen=True)
class Answer:
    message: Message
    code: ReplyCode
    reason: str
    task: str | None = None  # the task the message resolved to

    @property
    def accepted(self) -> bool:
        return self.code is ReplyCode.ACCEPTED


@dataclass(frozen=True)
class Rescheduled:
    """Tasks moved into the level (and earlier moves not started, returned to their levels)."""

    tasks: tuple[str, ...]
    level: int
    t_res: float
    window: float
    returned: tuple[str, ...] = ()


@dataclass(frozen=True)
class WentAhead:
    """Tasks of a later level taken into this one by an agent going ahead (ahead.py)."""

    agent: Agent
    tasks: tuple[str, ...]
    level: int
    why: str  # ahead | lookahead | fill | critical | reorder


@dataclass(frozen=True)
class LevelStarted:
    level: int


@dataclass(frozen=True)
class JobDone:
    pass


@dataclass(frozen=True)
class Fault:
    reason: str
    task: str | None = None


Action = (Assign | Withdraw | AbortRobot | HomeRobot | Answer | Rescheduled | WentAhead
          | LevelStarted | JobDone | Fault)
