"""What a robot failure would cost the job under given orders (DESIGN §3.4, beyond: the default
policy's orders, reorder.py and critical.py).

A robot task the human could take over may fail (the study's random/robot family: one in
seven); it then goes to the front of the human's level (communication.py). The job's end under
such a failure at the task's end is estimated from the orders' estimated ends: the human does
the task once the task they have in hand then is done, and the longest chain of its successors
follows; what of its time the human's idle time after the failure cannot absorb pushes their
later work back; and the job ends no sooner than without the failure.

An order change is safe when no such failure would end the job later, against the current
orders' own failure end (or their end), by ODDS times what the change saves without one
(risk-neutral if one such task in three failed: cautious against the study's one in seven). The
rule before, a veto of any failure that ended after the current orders do, kept a robot waiting
12 s for a slow operator's task rather than doing a 30-s task first (random/spread seed 3 shift
14: plain 107.5 s, the default 110.4 s; with this rule 98.0 s, the clairvoyant limit). Measured
by `cellctl study` over seeds 0-11 (the paper's cell, rest "real"): at ODDS 1 the paper cell's
delegation shifts close 81 % of the limit's gap, at 2 90 %, at 4 96 %, but at 4 three
cell/robot groups have a shift more than 2 % longer than plain, at 1 and 2 none.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from cellctl.core.model import Agent
from cellctl.core.scheduler.execution import Context, Execution

_EPS = 1e-6
ODDS = 2.0  # a failure may cost the job at most this many times what a change saves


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
    job = max(end.values(), default=0.0)
    out = {}
    for t in hand_over(ex, ctx, robot):
        at, need = end[t], ctx.human_time[t] * pace
        start = at  # the human takes it once their task in hand at `at` is done
        idle, prev = 0.0, at  # … and their gaps from then to their last end absorb it
        for a, b in spans:
            if a < at < b:
                start = b
            if b > at:
                idle += max(0.0, a - prev)
                prev = max(prev, b)
        out[t] = max(job, start + need + after.get(t, 0.0), last + max(0.0, need - idle))
    return out


def safe(fails: Mapping[str, float], now: Mapping[str, float], keep: float, end: float
         ) -> bool:
    """No failure under the new orders (`fails`, ending at `end`) would end the job later,
    than under the current ones (`now`, ending at `keep`), by ODDS times what the change saves
    without one."""
    return all(f - max(now.get(t, 0.0), keep) < ODDS * (keep - end) - _EPS
               for t, f in fails.items())
