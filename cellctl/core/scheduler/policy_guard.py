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
"""

from __future__ import annotations

import math

from cellctl.core.model import Agent
from cellctl.core.scheduler.execution import Context, Execution


def robot_starts(ex: Execution, ctx: Context, robot_remaining: float, horizon: float
                 ) -> list[tuple[str, int]]:
    """The robot's tasks in hand or starting within `horizon` s, in its order, at nominal,
    up to the first one that waits for a task of the human's: (task, its plan level)."""
    came = dict(ex.ahead_from)
    out = [(ex.robot, came.get(ex.robot, ex.level))] if ex.robot is not None else []
    # 0 when idle; the homing motion counts too; an unknown end (past nominal, stopped) can
    # come at any moment
    t = robot_remaining if math.isfinite(robot_remaining) else 0.0
    done = set(ex.finished) | {r for r, _ in out}
    for li in range(ex.level, ex.schedule.n_levels):
        for task in ex.schedule.level(Agent.ROBOT, li):
            if not (math.isfinite(t) and t < horizon):
                return out
            if not ctx.preds.get(task, frozenset()) <= done:
                return out  # it waits for the human: they are needed, not at risk
            out.append((task, came.get(task, li)))
            done.add(task)
            t += ctx.robot_time.get(task, 0.0)
    return out


def robot_successor_waits(ex: Execution, ctx: Context, task: str) -> bool:
    """A task the robot still has to do has `task` among its predecessors."""
    return any(task in ctx.preds.get(s, frozenset()) for lv in ex.schedule.robot for s in lv)


def failure_would_wait(ex: Execution, ctx: Context, task: str, level: int,
                       robot_remaining: float) -> bool:
    """The human going ahead with `task` (of their level `level`) could hold up the robot
    after a robot failure that plain execution would have met with the human free."""
    horizon = ctx.human_time.get(task, 0.0)
    return any(li < level and ctx.able(Agent.HUMAN, r) and robot_successor_waits(ex, ctx, r)
               for r, li in robot_starts(ex, ctx, robot_remaining, horizon))
