"""One scan of the Dynamic Scheduler (paper Alg. 1 with the errata of DESIGN §3.3).

Per scan: Communication (done, delegate, reassign; human before robot), then Reschedule while
the robot has nothing left in the level but earlier moves it has not started (those are undone
and decided again: pulled.py) and the human is still working, then `next` for each
free agent, and the level ends when *both* agents have nothing left in it (the printed `and` is
a misprint for `or`), the robot's T_home (pushed by an abort or a delegate) included. The
human's order changes only through messages, and under the default policy (`fill` with the
look-ahead) by its orders (reorder.py); Reschedule moves robot tasks only. A task starts
only when its predecessors are finished, so swaps can never break a precedence — at worst an
agent waits.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from cellctl.core.levels import level_number
from cellctl.core.model import Agent, SchedulerConfig
from cellctl.core.scheduler.ahead import fill_wait, go_ahead, next_later
from cellctl.core.scheduler.communication import communicate
from cellctl.core.scheduler.critical import critical_first
from cellctl.core.scheduler.execution import (
    AbortRobot,
    Action,
    Assign,
    Context,
    Execution,
    Fault,
    HomeRobot,
    JobDone,
    LevelStarted,
    Message,
    Rescheduled,
    WentAhead,
)
from cellctl.core.scheduler.policy_guard import failure_would_wait, holds
from cellctl.core.scheduler.pulled import pull, started, unpull, waits_for_moves
from cellctl.core.scheduler.reorder import reorder
from cellctl.core.scheduler.reschedule import candidates, reschedule, residual_time, window
from cellctl.core.scheduler.schedule import next_task, peek


@dataclass(frozen=True)
class ScanInputs:
    """The scheduler's slice of the input image for one scan."""

    messages: tuple[Message, ...] = ()
    robot_ready: bool = True  # the robot can take a command (idle: not homing, not stopped)
    human_estimate: tuple[str, float] | None = None  # monitorH: (task in hand, remaining s)
    robot_remaining: float = 0.0  # seconds until the robot is free; inf: not known
    hold: bool = False  # paused: finish what is in hand, start nothing new, move nothing
    pause_at_boundary: bool = False  # finish this level, start nothing of the next (panel lost)
    human_pace: float = 1.0  # real / nominal time of the human's tasks finished in the job
    robot_pace: float = 1.0  # … and of the robot's done since the job (re)started
    robot_held: float = 0.0  # s of protective stop within the robot's task in hand


PAPER = SchedulerConfig("paper", False)  # Alg. 2 as printed (the default is the study's)
WINDOWED = ("paper", "scaled")  # the policies that run Alg. 2's window and fill
AHEAD = ("ahead", "fill")  # the policies that take the robot ahead in its order
PACE_LIMITS = (0.5, 3.0)  # "scaled": a pace outside these is a mistake, not a speed
# the default's reorder (reorder.py) runs on the scan thread: a call took a median 1.2 ms
# and at most 3 ms with 10 tasks left, 1.3 / 15 ms with 20 (a job's first, its draws not yet
# cached), and uncapped 6.7 / 21 ms with 30 and 15 / 54 ms with 50 (the scan's period is
# 10 ms), so above this many tasks left (the study's random cells have 10-20) the orders
# stay as the rules made them
REORDER_MAX_TASKS = 20


def _in_hand_left(ex: Execution, ctx: Context, inp: ScanInputs) -> float:
    """monitorH's estimate for the human's task in hand (nominal without one)."""
    if ex.human is None:
        return 0.0
    est = inp.human_estimate
    return est[1] if est is not None and est[0] == ex.human else ctx.human_time.get(ex.human,
                                                                                    0.0)


def t_res(ex: Execution, ctx: Context, inp: ScanInputs, *, scaled: bool = False) -> float:
    """The human's estimated remaining time in the level (DESIGN §3.4).

    scaled: the tasks still to come count at the pace the human has kept in this job so far
    (the paper counts them at nominal, so a slow human's window is too short)."""
    in_hand = _in_hand_left(ex, ctx, inp)
    times = ctx.human_time
    if scaled:
        lo, hi = PACE_LIMITS
        pace = min(hi, max(lo, inp.human_pace))
        times = {t: times[t] * pace for t in ex.schedule.level(Agent.HUMAN, ex.level)}
    return residual_time(ex.schedule, ex.level, in_hand, times)


def robot_left(ex: Execution, ctx: Context, inp: ScanInputs, robot_ready: bool) -> float:
    """The robot's remaining time in the level: its task in hand (inf: not known) and its
    tasks still waiting there, at nominal."""
    return _robot_in_hand_left(ex, inp, robot_ready) + sum(
        ctx.robot_time[t] for t in ex.schedule.level(Agent.ROBOT, ex.level))


def _robot_in_hand_left(ex: Execution, inp: ScanInputs, robot_ready: bool) -> float:
    """The robot's task in hand, what is left of it (inf: not known; 0: none)."""
    return inp.robot_remaining if (ex.robot is not None or not robot_ready) else 0.0


def reschedule_live(ex: Execution, ctx: Context, policy: SchedulerConfig = PAPER) -> bool:
    """Reschedule would be called this scan: robot idle or about to be, human still working
    (or moves not started yet that may have to go back). Only the windowed policies read
    the estimate on every scan; going ahead acts on task ends, which are events."""
    if policy.reschedule not in WINDOWED:
        return False
    if ex.done or not _moves_to_decide(ex):
        return False
    if ex.pulled:
        return True
    return ex.human_busy_in_level() and bool(
        candidates(ex.schedule, ex.level, finished=ex.finished, robot_in_hand=ex.robot,
                   preds=ctx.preds, robot_time=ctx.robot_time))


def _moves_to_decide(ex: Execution) -> bool:
    """Reschedule's turn: the robot waits for moves (Alg. 2), or moves not started are left
    in a level the human has finished (a delegate took the human's last task): they go back."""
    return waits_for_moves(ex) or (bool(ex.pulled) and not ex.human_busy_in_level())


def step(ex: Execution, ctx: Context, inp: ScanInputs, *, reschedule_on: bool = True,
         policy: SchedulerConfig = PAPER) -> tuple[Execution, list[Action]]:
    """Run one scan of Alg. 1; return the new state and the actions for the agents.

    `policy` is the cell's `[scheduler]`; reschedule_on=False turns every policy off (plain
    level-by-level execution, the baseline of every comparison)."""
    mode = policy.reschedule if reschedule_on else "off"
    lookahead = policy.lookahead and reschedule_on
    ex, actions = communicate(ex, ctx, inp.messages)
    if any(isinstance(a, Fault) for a in actions):
        return ex, actions
    robot_ready = inp.robot_ready and not any(isinstance(a, AbortRobot | HomeRobot)
                                              for a in actions)
    while not ex.done:
        if mode in WINDOWED and not inp.hold and _moves_to_decide(ex):
            ex, acts = _reschedule(ex, ctx, inp, robot_ready, scaled=mode == "scaled")
            actions += acts
        if not inp.hold:
            ahead = mode in AHEAD
            both = lookahead and ahead  # no barrier left: no window needed
            if lookahead:  # go_ahead's own checks first, the guard only on a move
                new = go_ahead(ex, ctx, Agent.HUMAN,
                               None if both else robot_left(ex, ctx, inp, robot_ready))
                if new is not ex and not _lookahead_risky(ex, ctx, inp, robot_ready):
                    ex = _went(ex, new, Agent.HUMAN, "lookahead", actions)
            if mode == "fill" and both:
                ex = _reorder(ex, ctx, inp, robot_ready, actions)
            if ahead and robot_ready:
                ex = _went(ex, go_ahead(ex, ctx, Agent.ROBOT,
                                        None if both else t_res(ex, ctx, inp)),
                           Agent.ROBOT, "ahead", actions)
            if mode == "fill" and both and robot_ready:
                ex = _critical(ex, ctx, inp, actions)
            if mode == "fill" and robot_ready:
                ex = _went(ex, fill_wait(ex, ctx, _in_hand_left(ex, ctx, inp)), Agent.ROBOT,
                           "fill", actions)
            held = mode == "fill" and both and _held(ex, ctx, inp, robot_ready)
            ex, acts = _next(ex, ctx, Agent.HUMAN, not held)
            actions += acts
            ex, acts = _next(ex, ctx, Agent.ROBOT, robot_ready)
            actions += acts
        if not ex.level_empty():
            if (not inp.hold and robot_ready and ex.human is None and ex.robot is None):
                actions.append(_deadlock(ex, ctx))
            break
        if not robot_ready:
            break  # T_home (pushed by an abort or a delegate) is the robot's last work here
        ex = replace(ex, level=ex.level + 1, pulled=(), origin=(), ahead_from=())
        actions.append(JobDone() if ex.done else LevelStarted(ex.level))
        if inp.pause_at_boundary:
            break
    return ex, actions


def _critical(ex: Execution, ctx: Context, inp: ScanInputs, actions: list[Action]
              ) -> Execution:
    """The robot's critical task first (critical.py); a task from a later level went ahead."""
    key = (ex.level, ex.schedule, ex.finished, ex.human, ex.robot)
    if ex.decided == key:
        return ex  # nothing ended or moved since: the same answer (and 17 estimates saved)
    lo, hi = PACE_LIMITS
    new = critical_first(ex, _at_robot_pace(ctx, inp), min(hi, max(lo, inp.human_pace)),
                         _in_hand_left(ex, ctx, inp))
    if new is ex:
        return replace(ex, decided=key)
    before = set(ex.schedule.level(Agent.ROBOT, ex.level))
    if set(new.schedule.level(Agent.ROBOT, ex.level)) <= before:
        return new  # an order within the level: nothing went ahead
    return _went(ex, new, Agent.ROBOT, "critical", actions)


def _reorder(ex: Execution, ctx: Context, inp: ScanInputs, robot_ready: bool,
             actions: list[Action]) -> Execution:
    """Both agents' orders by a list schedule at the pace so far (reorder.py), looked at when
    an agent is free and something ended, started or moved since the last look; the tasks it
    brings into the level went ahead."""
    key = (ex.level, ex.schedule, ex.finished, ex.human, ex.robot)
    free = ex.human is None or (ex.robot is None and robot_ready)
    if not free or ex.decided_orders == key:
        return ex
    if _tasks_left(ex) > REORDER_MAX_TASKS:
        return replace(ex, decided_orders=key)  # the search would not fit in a scan
    lo, hi = PACE_LIMITS
    rem = _robot_in_hand_left(ex, inp, robot_ready) if ex.robot is not None else 0.0
    new = reorder(ex, _at_robot_pace(ctx, inp), min(hi, max(lo, inp.human_pace)),
                  _in_hand_left(ex, ctx, inp), rem)
    if new is ex:
        return replace(ex, decided_orders=key)
    known = dict(ex.plan_levels)
    ex = replace(ex, plan_levels=ex.plan_levels + tuple(
        (t, li) for agent in Agent for li in range(ex.level, ex.schedule.n_levels)
        for t in ex.schedule.level(agent, li) if t not in known))
    for agent in Agent:
        moved = replace(ex, schedule=ex.schedule.with_levels(agent, new.schedule.of(agent)))
        if set(moved.schedule.level(agent, ex.level)) <= set(ex.schedule.level(agent, ex.level)):
            ex = moved  # an order within the level: nothing went ahead
        else:
            ex = _went(ex, moved, agent, "reorder", actions)
    return ex


ROBOT_PACE_BAND = 0.02  # a robot pace this close to 1 is the scan's grid (the study's 50-ms
# scan at a 5-s task's start and at its end), not a slower robot: the nominal times stand


def _at_robot_pace(ctx: Context, inp: ScanInputs) -> Context:
    """The job's context with the robot's times at its pace so far in the job, for the
    default's orders (reorder.py, critical.py: a robot slower than nominal makes its own chain
    the job's end sooner); the look-ahead's and fill's checks keep the nominal times."""
    lo, hi = PACE_LIMITS
    pace = min(hi, max(lo, inp.robot_pace))
    if abs(pace - 1.0) < ROBOT_PACE_BAND:
        return ctx
    return replace(ctx, robot_time={t: v * pace for t, v in ctx.robot_time.items()})


def _tasks_left(ex: Execution) -> int:
    """The job's tasks not yet finished, in this level and the later ones."""
    return sum(t not in ex.finished for agent in Agent
               for li in range(ex.level, ex.schedule.n_levels)
               for t in ex.schedule.level(agent, li))


def _held(ex: Execution, ctx: Context, inp: ScanInputs, robot_ready: bool) -> bool:
    """The look-ahead's guard under the default's orders (reorder.py): the human's next task
    came from a later plan level than the robot's task in hand, so taking it is going ahead,
    and policy_guard.py's rule holds them while that task is about to end."""
    if ex.human is not None or ex.robot is None or not ex.plan_levels:
        return False
    nxt = peek(ex.schedule, Agent.HUMAN, ex.level)
    levels = dict(ex.plan_levels)
    if nxt is None or nxt not in levels:
        return False
    rem = _robot_in_hand_left(ex, inp, robot_ready)
    robot_level = dict(ex.ahead_from).get(ex.robot, levels.get(ex.robot, ex.level))
    return math.isfinite(rem) and holds(ex, ctx, ex.robot, robot_level, nxt, levels[nxt], rem)


def _lookahead_risky(ex: Execution, ctx: Context, inp: ScanInputs, robot_ready: bool) -> bool:
    """The human's next later task could make a failed robot task wait (policy_guard.py)."""
    if ex.human is not None:
        return False
    nxt = next_later(ex.schedule, Agent.HUMAN, ex.level)
    if nxt is None:
        return False
    return failure_would_wait(ex, ctx, nxt[1], nxt[0], _robot_in_hand_left(ex, inp, robot_ready))


def _went(ex: Execution, new: Execution, agent: Agent, why: str, actions: list[Action]
          ) -> Execution:
    """`new`, with a WentAhead action for the tasks it brought into the level, if any."""
    if new is not ex:
        before = set(ex.schedule.level(agent, ex.level))
        moved = tuple(t for t in new.schedule.level(agent, ex.level) if t not in before)
        actions.append(WentAhead(agent, moved, ex.level, why))
        if agent is Agent.ROBOT:
            came = tuple((t, found[1]) for t in moved
                         if (found := ex.schedule.find(t)) is not None)
            new = replace(new, ahead_from=ex.ahead_from + came)
    return new


def _reschedule(ex: Execution, ctx: Context, inp: ScanInputs, robot_ready: bool, *,
                scaled: bool = False) -> tuple[Execution, list[Action]]:
    """Alg. 2 on the schedule with the not-started moves undone; no action if nothing changes.

    With the human done in the level the window is gone: the moves go back.
    """
    base = unpull(ex)
    new, moved, tr, w = base.schedule, (), 0.0, 0.0
    if base.human_busy_in_level():
        tr = t_res(base, ctx, inp, scaled=scaled)
        rem = inp.robot_remaining if (ex.robot is not None or not robot_ready) else 0.0
        w = window(tr, rem)
        new, moved = reschedule(base.schedule, ex.level, t_res=tr, robot_remaining=rem,
                                robot_in_hand=ex.robot, finished=ex.finished,
                                preds=ctx.preds, robot_time=ctx.robot_time)
    if moved == ex.pulled:
        return ex, []
    here = ex.schedule.level(Agent.ROBOT, ex.level)
    returned = tuple([t for t in ex.pulled if t in here and t not in moved])
    return pull(base, new, moved), [Rescheduled(moved, ex.level, tr, w, returned)]


def _next(ex: Execution, ctx: Context, agent: Agent, ready: bool
          ) -> tuple[Execution, list[Action]]:
    """`next(T, S(l))` for a free agent, once the task's predecessors are finished."""
    if not ready or ex.in_hand(agent) is not None:
        return ex, []
    t = peek(ex.schedule, agent, ex.level)
    if t is None or not ctx.preds.get(t, frozenset()) <= ex.finished:
        return ex, []
    t, s = next_task(ex.schedule, agent, ex.level)
    assert t is not None
    ex = started(replace(ex, schedule=s), t) if agent is Agent.ROBOT else replace(ex, schedule=s)
    return ex.holding(agent, t), [Assign(agent, t, ex.level)]


def _deadlock(ex: Execution, ctx: Context) -> Fault:
    waiting = [t for t in (peek(ex.schedule, a, ex.level) for a in Agent) if t]
    missing = sorted({p for t in waiting for p in ctx.preds.get(t, frozenset())} - ex.finished)
    return Fault(f"deadlock in level {level_number(ex.level)}: {', '.join(waiting)} wait for "
                 f"{', '.join(missing) or 'nothing'}", waiting[0] if waiting else None)
