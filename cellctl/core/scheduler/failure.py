"""What a robot failure would cost the job under given orders (DESIGN §3.4, beyond: the
default policy's orders, reorder.py and critical.py).

A robot task the human could take over may fail (the study's random/robot family: one in
seven); it then goes to the front of the human's level (communication.py), so the human
takes it once their task in hand is done, and the tasks that wait for it wait for the human.
The job's end under such a failure at the task's end is estimated from the orders' estimated
ends: the task's human time less the human's idle time after the failure (what that idle
time cannot absorb pushes the human's later work back), at least the failure's end plus that
time, then the longest chain of its successors. An order change is safe when no failure
would cost the job more, against the current orders (or their end), than the change saves
without one: a veto of any later failure end instead kept a robot waiting 12 s for a slow
operator's task rather than doing a 30-s task first (measured, random/spread seed 3 shift 14:
plain 107.5 s, the default 110.4, now 98.0 = the clairvoyant limit).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from cellctl.core.model import Agent
from cellctl.core.scheduler.execution import Context, Execution

_EPS = 1e-6


def hand_over(ex: Execution, ctx: Context, robot: Sequence[str]) -> list[str]:
    """The robot's tasks still to start that the human could be handed."""
    return [t for t in robot if t != ex.robot and ctx.able(Agent.HUMAN, t)]


def failure_ends(ex: Execution, ctx: Context, human: Sequence[str], robot: Sequence[str],
                 pace: float, end: Mapping[str, float], after: Mapping[str, float]
                 ) -> dict[str, float]:
    """Each hand-over task's job end if it failed at its end (module docstring); `end`: the
    orders' estimated ends, `after`: each task's longest chain of successors."""
    spans = [(0.0 if t == ex.human else end[t] - ctx.human_time.get(t, 0.0) * pace, end[t])
             for t in human if t in end]
    last = max((b for _, b in spans), default=0.0)
    out = {}
    for t in hand_over(ex, ctx, robot):
        at, need = end[t], ctx.human_time[t] * pace
        idle, prev = 0.0, at  # the human's gaps between the failure and their last end
        for a, b in spans:
            if b > at:
                idle += max(0.0, a - prev)
                prev = max(prev, b)
        out[t] = max(at + need, last + need - idle) + after.get(t, 0.0)
    return out


def safe(fails: Mapping[str, float], now: Mapping[str, float], keep: float, end: float
         ) -> bool:
    """No failure under the new orders (`fails`, ending at `end`) would end the job later,
    than under the current ones (`now`, ending at `keep`), by as much as the change saves."""
    return all(f - max(now.get(t, 0.0), keep) < keep - end - _EPS for t, f in fails.items())
