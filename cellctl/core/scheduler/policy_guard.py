"""When the human may not go ahead: a robot failure would find them busy (DESIGN §3.4, beyond).

Going ahead keeps each agent's order, so with fixed real durations it can only bring starts
forward — until the robot fails a task (or runs past its timeout) and delegates it: the task
goes to the front of the human's current level. Behind the barrier the human would have been
free to take it at once; gone ahead, they finish the later task first, and every robot task
that waits for the failed one waits that much longer (the study's random/robot family: up to
+10 % makespan against plain execution). The human's own later tasks lose nothing (the human
does the same work in a different order), so the risk is a robot successor only.

The guard: the human goes ahead with task G, of their level L_G, only if no robot task that
may start while the human works on G (the task in hand, then the robot's order at nominal
times, as long as it starts before G's nominal time is over; a robot whose end is not known,
past its nominal time or stopped, may end at once) is one that plain execution
would have the human wait for at the barrier — a task of a level before L_G, counting a task
the robot took ahead at the level it came from — that the human could be handed and that a
task the robot still has to do waits for. The walk stops at the first robot task that
waits for the human: then the human's work is what the robot needs, and holding them back
would only stall both.

And only while the wait is short: for such a robot task that ends, at nominal, within
HOLD_SHARE of G's nominal time (an unknown end counts as now). Holding the human costs the job
that wait whenever their work is the longer chain, on every shift; going ahead costs G's
remainder only when the robot does fail back. Measured by `cellctl study` (the paper's cell
with rest "real", 40 random cells a seed): held for any such task, the human lost
random/slow 11-19 points of the limit's gap (seed 1: 36 % closed against 55 % with no
guard); with no guard one random/robot shift of 120 came out 8.9 % longer than plain (seed 2:
a 1-s wait for the robot's task against a 17-s G); at a share of 0.1 the first is nearly all
won back (54 %) and the second held (no shift more than 0.9 % longer). Under the default's
orders (reorder.py) every task waits in the current level, so dynamic.py keeps the plan level
each came from and applies the same rule, on the robot's task in hand, before the human
starts a task of a later plan level (without it that random/robot shift was +8.9 % again).
"""

from __future__ import annotations

import math

from cellctl.core.model import Agent
from cellctl.core.scheduler.execution import Context, Execution

HOLD_SHARE = 0.1  # hold the human only for robot work ending within this share of G's time


def robot_starts(ex: Execution, ctx: Context, robot_remaining: float, horizon: float
                 ) -> list[tuple[str, int, float]]:
    """The robot's tasks in hand or starting within `horizon` s, in its order, at nominal,
    up to the first one that waits for a task of the human's: (task, its plan level, when
    it ends from now)."""
    came = dict(ex.ahead_from)
    # 0 when idle; the homing motion counts too; an unknown end (past nominal, stopped) can
    # come at any moment
    t = robot_remaining if math.isfinite(robot_remaining) else 0.0
    out = [(ex.robot, came.get(ex.robot, ex.level), t)] if ex.robot is not None else []
    done = set(ex.finished) | {r for r, _, _ in out}
    for li in range(ex.level, ex.schedule.n_levels):
        for task in ex.schedule.level(Agent.ROBOT, li):
            if not (math.isfinite(t) and t < horizon):
                return out
            if not ctx.preds.get(task, frozenset()) <= done:
                return out  # it waits for the human: they are needed, not at risk
            t += ctx.robot_time.get(task, 0.0)
            out.append((task, came.get(task, li), t))
            done.add(task)
    return out


def robot_successor_waits(ex: Execution, ctx: Context, task: str) -> bool:
    """A task the robot still has to do has `task` among its predecessors."""
    return any(task in ctx.preds.get(s, frozenset()) for lv in ex.schedule.robot for s in lv)


def failure_would_wait(ex: Execution, ctx: Context, task: str, level: int,
                       robot_remaining: float) -> bool:
    """The human going ahead with `task` (of their level `level`) could hold up the robot
    after a robot failure that plain execution would have met with the human free, and
    waiting for that robot work to end is short beside `task` (HOLD_SHARE)."""
    horizon = ctx.human_time.get(task, 0.0)
    return any(holds(ex, ctx, r, li, task, level, end)
               for r, li, end in robot_starts(ex, ctx, robot_remaining, horizon))


def holds(ex: Execution, ctx: Context, robot_task: str, robot_level: int, task: str,
          level: int, end: float) -> bool:
    """The rule for one robot task (of plan level `robot_level`, ending `end` s from now):
    the human's `task` of the later level `level` waits for it — the robot's failure would
    be handed back to a human already gone ahead, and the wait is short (HOLD_SHARE)."""
    return (robot_level < level and ctx.able(Agent.HUMAN, robot_task)
            and robot_successor_waits(ex, ctx, robot_task)
            and end <= HOLD_SHARE * ctx.human_time.get(task, 0.0))
