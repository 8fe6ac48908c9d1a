"""Both agents' orders by a list schedule at the real pace so far (DESIGN §3.4, beyond: the
default policy, `fill` with the look-ahead).

With both barriers gone the plan's levels no longer pace the job, and the orders the MILP
chose for nominal times need not serve the real ones: a slow operator's chain may make a robot
task that waits on three of their tasks the job's end, while the plan has them do first a task
whose successor the robot could do at any time (measured, random/slow seed 1 shift 31: plain
141.8 s, the plan's orders without barriers 141.8 s, the clairvoyant limit 130.0 s; these
orders 130.1 s). So when an agent is free and something ended, started or moved since the
last look, the rest of the job is list-scheduled at the estimated times — the human's task in
hand by monitorH, their later tasks at the pace kept so far in the job, the robot's at its
own pace so far (dynamic.py), its task in hand by what is left of it — under a few priorities
(the longest chain over the precedences; that plus the other agent's chain it frees; the chain
after the task, shorter tasks first) and seeded perturbations of the first two. Of the orders
that end earliest at nominal times and in which a robot task the human could take over would,
failing at its end, not cost the job more than the change saves (failure.py), the one with
the least sum over the draws critical.py weighs replaces both agents' orders if it ends no
later on any draw (a change only the point estimate favours is not made; asking it to end
earlier on three in four draws as well refused orders that save 11 s wherever the operator's
own chain does not end the job: random/spread seed 3 shift 14). Where none ends earlier but
a robot order ends no later on every draw, the one in which such a failure would end the job
soonest (the latest, then the sum over those tasks) is taken, the human's order kept: a
failure or overrun found early is absorbed while the operator has slack (measured, cell/robot
seed 2: four shifts 7-17 s shorter, each within 0.3 s of its limit; a random/robot shift
whose task the human needs 49 s for, against the robot's 5, stays early in the robot's
order: 120.1 s against plain 144.0, limit 119.9). The human's new order is what the display
shows next; a task still starts only once its predecessors are finished, so a wrong estimate
can make an agent wait, never break a precedence.
"""

from __future__ import annotations

import math
import random
from collections.abc import Sequence
from dataclasses import replace

from cellctl.core.model import Agent
from cellctl.core.scheduler import failure
from cellctl.core.scheduler.critical import (
    DRAWS,
    agent_orders,
    chain_tails,
    estimated_end,
    estimated_ends,
    failure_ends,
    wins,
)
from cellctl.core.scheduler.execution import Context, Execution
from cellctl.core.scheduler.schedule import Schedule

TRIES = 24  # perturbed priorities tried besides the two base ones (seeded: same every run)
JITTER = 0.3  # … each a uniform factor in 1 ± JITTER on a task's chain
WIN = 0.0  # the share of draws on which a new order must end earlier (none later)
SHORTLIST = 4  # the earliest orders at nominal weighed on every draw
_EPS = 1e-6


def list_orders(ex: Execution, ctx: Context, pace: float, human_left: float,
                robot_left: float, priority: dict[str, float]) -> tuple[list[str], list[str]]:
    """Each agent's order when, from now, a free agent always starts the ready task of its
    own with the highest priority (ties: the current order), at the estimated times."""
    human, robot = agent_orders(ex, ex.schedule)
    mine = {t: Agent.HUMAN for t in human} | {t: Agent.ROBOT for t in robot}
    rank = {t: k for k, t in enumerate(human + robot)}
    dur = {t: ctx.human_time.get(t, 0.0) * pace for t in human}
    dur.update({t: ctx.robot_time.get(t, 0.0) for t in robot})
    end: dict[str, float] = {}
    free = {Agent.HUMAN: 0.0, Agent.ROBOT: 0.0}
    out: dict[Agent, list[str]] = {Agent.HUMAN: [], Agent.ROBOT: []}
    for agent, t, left in ((Agent.HUMAN, ex.human, human_left),
                           (Agent.ROBOT, ex.robot, robot_left)):
        if t is not None:
            end[t] = free[agent] = left
            out[agent].append(t)
    todo = [t for t in human + robot if t not in end]
    # the ready tasks kept as their predecessors end (this runs on the scan thread: see
    # dynamic.REORDER_MAX_TASKS); the key ends in the task's rank, so the pick is unique
    preds = {t: [p for p in ctx.preds.get(t, ()) if p in mine] for t in todo}
    tie = {t: (-priority.get(t, 0.0), rank[t]) for t in todo}
    waiting = {t: sum(p not in end for p in preds[t]) for t in todo}
    succ: dict[str, list[str]] = {}
    for t in todo:
        for p in preds[t]:
            if p not in end:
                succ.setdefault(p, []).append(t)
    # a ready task's predecessors have all ended: the earliest it may start, but for its agent
    ready = {t: max((end[p] for p in preds[t]), default=0.0) for t in todo if not waiting[t]}
    while ready:
        best: tuple[float, float, int] | None = None
        pick = todo[0]
        for t, at in ready.items():
            f = free[mine[t]]
            key = (f if f > at else at, *tie[t])
            if best is None or key < best:
                best, pick = key, t
        assert best is not None
        end[pick] = free[mine[pick]] = best[0] + dur[pick]
        out[mine[pick]].append(pick)
        todo.remove(pick)
        del ready[pick]
        for n in succ.get(pick, ()):
            waiting[n] -= 1
            if not waiting[n]:
                ready[n] = max(end[p] for p in preds[n])
    # what is left waits on work outside the job's orders: kept as it is
    for t in todo:
        out[mine[t]].append(t)
    return out[Agent.HUMAN], out[Agent.ROBOT]


def handing_over(ex: Execution, ctx: Context, tail: dict[str, float]) -> dict[str, float]:
    """Each task's chain plus the longest chain of the other agent's that waits for it: a
    task that frees the other agent's work goes before a longer one that frees nothing."""
    human, robot = agent_orders(ex, ex.schedule)
    mine = {t: Agent.HUMAN for t in human} | {t: Agent.ROBOT for t in robot}
    out = dict(tail)
    for t, agent in mine.items():
        for p in ctx.preds.get(t, ()):
            if p in mine and mine[p] is not agent:
                out[p] = max(out[p], tail[p] + tail[t])
    return out


def with_orders(ex: Execution, human: Sequence[str], robot: Sequence[str]) -> Schedule:
    """The schedule with each agent's tasks still to start in the given order, all in the
    current level (no barrier is left to keep them apart)."""
    s = ex.schedule
    empty: tuple[tuple[str, ...], ...] = ((),) * s.n_levels
    h = [t for t in human if t != ex.human]
    r = [t for t in robot if t != ex.robot]
    hl = list(empty)
    rl = list(empty)
    hl[ex.level], rl[ex.level] = tuple(h), tuple(r)
    return Schedule(human=tuple(hl), robot=tuple(rl))


def reorder(ex: Execution, ctx: Context, pace: float, human_left: float, robot_left: float
            ) -> Execution:
    """Both agents' orders replaced by the best list schedule's if it wins on the draws
    (module docstring); `ex` unchanged otherwise."""
    if ex.done:
        return ex
    s = ex.schedule
    keep = [estimated_end(ex, ctx, s, pace, human_left, k, robot_left) for k in range(DRAWS)]
    tail = chain_tails(ex, ctx, pace, human_order=False)  # the order is what is chosen
    hand = handing_over(ex, ctx, tail)
    human, robot = agent_orders(ex, s)
    own = {t: ctx.human_time.get(t, 0.0) * pace for t in human}
    own.update({t: ctx.robot_time.get(t, 0.0) for t in robot})
    # the chain after each task, the shorter task first among equal ones: what is handed
    # over or found failing comes sooner (candidates for the hedge below)
    succ = {t: tail[t] - own.get(t, 0.0) for t in tail}  # the chain after each task
    after = {t: tail[t] - own.get(t, 0.0) * 1.001 for t in tail}
    rng = random.Random(0)
    prios = [tail, hand, after] + [
        {t: v * rng.uniform(1 - JITTER, 1 + JITTER) for t, v in base.items()}
        for _ in range(TRIES // 2) for base in (tail, hand)]
    def nominal(c: Schedule) -> tuple[float, dict[str, float]]:
        """The job's end at nominal and each hand-over task's failure end (failure_ends)."""
        end = estimated_ends(ex, ctx, c, pace, human_left, 0, robot_left)
        return (math.inf, {}) if end is None else (
            max(end.values(), default=0.0),
            failure.failure_ends(ex, ctx, *agent_orders(ex, c), pace, end, succ))

    now = failure_ends(ex, ctx, s, pace, human_left, robot_left, succ)
    exposed = (max(now.values(), default=0.0), sum(now.values()))
    earlier: list[tuple[float, Schedule, dict[str, float]]] = []
    hedges: list[tuple[tuple[float, float], Schedule]] = []
    seen: set[Schedule] = {s}
    tried: set[Schedule] = set()
    for prio in prios:
        cand = with_orders(ex, *list_orders(ex, ctx, pace, human_left, robot_left, prio))
        if cand in tried:
            continue
        tried.add(cand)
        e, fails = nominal(cand)
        if e > keep[0] - _EPS:  # not earlier: at most the robot's order changes (a hedge)
            cand = with_orders(ex, human, cand.robot[ex.level])
            if cand in seen:
                continue
            e, fails = nominal(cand)
        if cand in seen or e > keep[0] + _EPS:
            continue
        seen.add(cand)
        if e < keep[0] - _EPS:
            earlier.append((e, cand, fails))
        else:
            f = fails.values()
            hedges.append(((max(f, default=0.0), sum(f)), cand))
    # of the earliest few at nominal in which no robot task's failure would cost the job more
    # than the change saves (failure.py), the one that wins on the draws with the least sum
    safe = [(e, c) for e, c, fails in earlier if failure.safe(fails, now, keep[0], e)]
    picked: tuple[float, Schedule] | None = None
    for _, cand in sorted(safe, key=lambda x: x[0])[:SHORTLIST]:
        ends = wins(ex, ctx, cand, pace, human_left, keep, robot_left, WIN)
        if ends is not None and (picked is None or sum(ends) < picked[0] - _EPS):
            picked = (sum(ends), cand)
    if picked is not None:
        return replace(ex, schedule=picked[1])
    # else the robot's order that ends no later on any draw and that a failure ends soonest
    for x, cand in sorted(hedges, key=lambda x: x[0]):
        if x[0] > exposed[0] + _EPS or (x[0] > exposed[0] - _EPS and x[1] > exposed[1] - _EPS):
            break
        if all(estimated_end(ex, ctx, cand, pace, human_left, k, robot_left) <= keep[k] + _EPS
               for k in range(1, DRAWS)):
            return replace(ex, schedule=cand)
    return ex
