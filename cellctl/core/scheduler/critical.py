"""The robot's next task by the job's estimated end (DESIGN §3.4, beyond: `fill` with the
look-ahead).

With both barriers gone (`reschedule = "fill"`, `lookahead = true`) the levels no longer pace
the job; the longest chain of work still to do does, and the plan's robot order need not serve
it: the MILP balances levels, it does not see the chain through the barrier (measured,
random/robot: the robot doing a long task of level 3 while the human waits for its 8-s task of
level 4). So when the robot is free, each of its tasks still to start, in any level, whose
missing predecessors are only in the human's hands, is tried first: the job's end is estimated
with each agent in its order and no barrier (the human's task in hand by monitorH, their later
tasks at the pace kept so far in the job, the robot's at its own, dynamic.py), on the nominal
times and on DRAWS − 1 seeded lognormal draws of every task's time. A task goes first only if
the job then ends earlier at nominal times than in the robot's order, no later on any draw and
earlier on three in four of them (so at nominal times a job never ends later than going ahead
in the plan's order, and a move that only nominal times favour is not made: measured, moves
taken on nominal times alone made a random/robot shift 6 % longer than plain, and on half the
draws random/slow shifts 3 % longer); of those, the earliest on the draws' sum. Only while the
human still works in the level: a human done with it would wait at the barrier for the moved
task whenever the look-ahead's guard holds them. The decision is taken again only when a task
ends, starts or moves (dynamic.py keeps the state it was taken in), not on every scan's new
estimate. Nor when a robot task the human could take over would, failing at its end, cost the
job more than the move saves (failure.py: the paper cell's robot shifts, seed 5 shift 16, moved
a 22-s task before the one the human was then handed at its end, +3.3 % against plain). The
human's order is never touched (§3.3). `fill` then runs ready tasks that fit before it if it
still waits for the human.
"""

from __future__ import annotations

import functools
import math
import random
from dataclasses import replace

from cellctl.core.model import Agent
from cellctl.core.scheduler import failure
from cellctl.core.scheduler.execution import Context, Execution
from cellctl.core.scheduler.schedule import Schedule, blocked_task

_EPS = 1e-6
DRAWS = 17  # nominal and 16 draws of the tasks' times
WIN = 0.75  # … a move must win on three in four of them and lose on none
SPREAD = 0.3  # the draws' lognormal sigma (a person's times; the study's families: 0.15-0.3)


def chain_tails(ex: Execution, ctx: Context, pace: float, human_order: bool = True
                ) -> dict[str, float]:
    """Each unfinished task's longest chain to the job's end (its own time included) over
    the precedences and (human_order) the human's order, the human's task in hand first."""
    human, robot = agent_orders(ex, ex.schedule)
    dur: dict[str, float] = {t: ctx.human_time.get(t, 0.0) * pace for t in human}
    dur.update({t: ctx.robot_time.get(t, 0.0) for t in robot})
    succ: dict[str, list[str]] = {t: [] for t in dur}
    for t in dur:
        for p in ctx.preds.get(t, ()):
            if p in succ:
                succ[p].append(t)
    for a, b in zip(human, human[1:] if human_order else [], strict=False):
        succ[a].append(b)
    tail: dict[str, float] = {}

    def up(t: str) -> float:
        if t not in tail:
            tail[t] = dur[t] + max((up(q) for q in succ[t]), default=0.0)
        return tail[t]

    for t in dur:
        up(t)
    return tail


def agent_orders(ex: Execution, s: Schedule) -> tuple[list[str], list[str]]:
    """Each agent's order from now: the task in hand, then the rest level by level (kept
    for the last few schedules: the estimates ask for the same ones many times a scan)."""
    human, robot = _orders(ex.level, ex.human, ex.robot, s)
    return list(human), list(robot)


@functools.lru_cache(maxsize=512)
def _orders(level: int, in_human: str | None, in_robot: str | None, s: Schedule
            ) -> tuple[tuple[str, ...], tuple[str, ...]]:
    human = ((in_human,) if in_human is not None else ()) + tuple(
        t for li in range(level, s.n_levels) for t in s.level(Agent.HUMAN, li))
    robot = ((in_robot,) if in_robot is not None else ()) + tuple(
        t for li in range(level, s.n_levels) for t in s.level(Agent.ROBOT, li))
    return human, robot


@functools.cache
def spread(k: int, task: str) -> float:
    """Draw k of a task's time factor (k = 0: nominal): lognormal, sigma SPREAD, seeded by
    the task's name, so every scan weighs the same futures."""
    return 1.0 if k == 0 else random.Random(f"{k}-{task}").lognormvariate(0.0, SPREAD)


def estimated_end(ex: Execution, ctx: Context, s: Schedule, pace: float, human_left: float,
                  k: int = 0, robot_left: float | None = None) -> float:
    """When the job would end with each agent in its order of `s`, no barrier, every task at
    its start's earliest (the human's in hand by monitorH, later ones at the pace; the
    robot's in hand `robot_left`, None: its nominal time); inf when the orders and the
    precedences wait on each other."""
    end = estimated_ends(ex, ctx, s, pace, human_left, k, robot_left)
    return math.inf if end is None else max(end.values(), default=0.0)


def estimated_ends(ex: Execution, ctx: Context, s: Schedule, pace: float, human_left: float,
                   k: int = 0, robot_left: float | None = None) -> dict[str, float] | None:
    """Each task's end by `estimated_end`'s rule; None when the orders and the precedences
    wait on each other."""
    human, robot = agent_orders(ex, s)
    dur = {t: ctx.human_time.get(t, 0.0) * pace * spread(k, t) for t in human}
    dur.update({t: ctx.robot_time.get(t, 0.0) * spread(k, t) for t in robot})
    if ex.human is not None:
        dur[ex.human] = human_left
    if ex.robot is not None and robot_left is not None and math.isfinite(robot_left):
        dur[ex.robot] = robot_left
    after: dict[str, list[str]] = {t: [p for p in ctx.preds.get(t, ()) if p in dur]
                                   for t in dur}
    for seq in (human, robot):
        for a, b in zip(seq, seq[1:], strict=False):
            after[b].append(a)
    end: dict[str, float] = {}
    state: dict[str, int] = {}
    for root in dur:
        stack = [root]
        while stack:
            t = stack[-1]
            if t in end:
                stack.pop()
                continue
            todo = [p for p in after[t] if p not in end]
            if not todo:
                end[t] = dur[t] + max((end[p] for p in after[t]), default=0.0)
                stack.pop()
                continue
            if state.get(t):
                return None  # a cycle: the robot would wait for work that waits for it
            state[t] = 1
            stack.extend(todo)
    return end


def critical_first(ex: Execution, ctx: Context, pace: float, human_left: float) -> Execution:
    """Put first in the robot's current level the task of the robot's still to start (any
    level, not waiting for the robot's own work) with which the job ends earliest at the
    estimated times, if that is earlier than in the robot's order — so at nominal times it
    never ends later than going ahead in the plan's order. Ties: the longer chain, then the
    plan's order. `ex` unchanged when the robot holds a task or nothing is better."""
    if ex.done or ex.robot is not None or not ex.human_busy_in_level():
        return ex  # a human done with the level would wait for the moved task at the barrier
    s = ex.schedule
    waiting = {t for li in range(ex.level, s.n_levels) for t in s.level(Agent.ROBOT, li)}
    if len(waiting) < 2:
        return ex
    tail = chain_tails(ex, ctx, pace)
    keep = [estimated_end(ex, ctx, s, pace, human_left, k) for k in range(DRAWS)]
    after = _after(ex, ctx, pace)
    now = failure_ends(ex, ctx, s, pace, human_left, None, after)
    in_hand = [t for t in (ex.human, ex.robot) if t is not None]
    first = s.level(Agent.ROBOT, ex.level)[:1]
    best: tuple[float, float, int] | None = None
    chosen: Schedule | None = None
    k = 0
    for li in range(ex.level, s.n_levels):
        for t in s.level(Agent.ROBOT, li):
            k += 1
            if (t,) == first or ctx.preds.get(t, frozenset()) & waiting:
                continue  # already first, or waits for the robot's own work
            moved = _to_front(s, ex.level, li, t)
            ends = []
            for d in range(DRAWS):  # earlier at nominal, never later on a draw
                e = estimated_end(ex, ctx, moved, pace, human_left, d)
                if e > keep[d] - (_EPS if d == 0 else -_EPS) or (d == 0 and not failure.safe(
                        failure_ends(ex, ctx, moved, pace, human_left, None, after), now,
                        keep[0], e)):
                    break
                ends.append(e)
            else:
                if sum(e < kd - _EPS for e, kd in zip(ends, keep, strict=True)) < WIN * DRAWS:
                    continue
                key = (sum(ends), -tail[t], k)
                if (best is None or key < best) and blocked_task(
                        moved, ex.level, ctx.preds, ex.finished, in_hand) is None:
                    best, chosen = key, moved
    return ex if chosen is None else replace(ex, schedule=chosen)


def _after(ex: Execution, ctx: Context, pace: float) -> dict[str, float]:
    """Each task's longest chain of successors over the precedences (failure.py)."""
    tail = chain_tails(ex, ctx, pace, human_order=False)
    human, robot = agent_orders(ex, ex.schedule)
    own = {t: ctx.human_time.get(t, 0.0) * pace for t in human}
    own.update({t: ctx.robot_time.get(t, 0.0) for t in robot})
    return {t: v - own.get(t, 0.0) for t, v in tail.items()}


def failure_ends(ex: Execution, ctx: Context, s: Schedule, pace: float, human_left: float,
                 robot_left: float | None, after: dict[str, float]) -> dict[str, float]:
    """For each robot task still to start that the human could take over, the job's end if
    it failed at its end (failure.py), at nominal (a task waiting for ever: inf)."""
    end = estimated_ends(ex, ctx, s, pace, human_left, 0, robot_left)
    human, robot = agent_orders(ex, s)
    if end is None:
        return {t: math.inf for t in failure.hand_over(ex, ctx, robot)}
    return failure.failure_ends(ex, ctx, human, robot, pace, end, after)


def wins(ex: Execution, ctx: Context, moved: Schedule, pace: float, human_left: float,
         keep: list[float], robot_left: float | None = None, share: float = WIN
         ) -> list[float] | None:
    """The estimated ends with `moved` on every draw if it wins (earlier at nominal, never
    later on a draw, earlier on `share` of them), else None."""
    ends = []
    for d in range(DRAWS):
        e = estimated_end(ex, ctx, moved, pace, human_left, d, robot_left)
        if e > keep[d] - (_EPS if d == 0 else -_EPS):
            return None
        ends.append(e)
    if sum(e < kd - _EPS for e, kd in zip(ends, keep, strict=True)) < share * DRAWS:
        return None
    return ends


def _to_front(s: Schedule, level: int, li: int, task: str) -> Schedule:
    s = s.with_level(Agent.ROBOT, li, tuple(t for t in s.level(Agent.ROBOT, li) if t != task))
    return s.with_level(Agent.ROBOT, level, (task,) + s.level(Agent.ROBOT, level))
