"""What a robot failure would cost under given orders (core/scheduler/failure.py), and the
default policy's order changes weighed against it (reorder.py, critical.py).

Hand-worked: the human has H in hand (human only, 1 or 6.5 s left), then K (human only,
20 s, waits for nothing). The robot is free; its order is W (15 s, after H; the human could do
it in 10 s) then L (30 s, robot only, waits for nothing).

- Current orders, H with 6.5 s left: W waits for H, 6.5-21.5; L 21.5-51.5; the human's K
  6.5-26.5. The job ends at 51.5.
- L first: L 0-30, W 30-45: the job ends at 45, 6.5 s earlier; at every draw of the times W's
  wait for H is gone, so never later.
- W failing at its end: in the current orders at 21.5, when the human is in K until 26.5
  with nothing after: they take it then, 26.5-36.5. With L first, at 45: the human has been
  idle since 26.5, so 45-55. That failure ends the job 3.5 s later than the current orders
  end (55 against 51.5), less than the 6.5 s L first saves: L goes first. (The earlier rule
  refused any order whose failure ended after the current orders' end.)
- H with 1 s left: the current orders end at 1 + 15 + 30 = 46, L first at 45, 1 s earlier;
  W's failure then ends at 55, 9 s after 46: that costs more than the change saves, and the
  orders stay.
"""

from __future__ import annotations

from cellctl.core.model import Agent
from cellctl.core.scheduler import failure
from cellctl.core.scheduler.critical import critical_first, estimated_end
from cellctl.core.scheduler.execution import Context, Execution
from cellctl.core.scheduler.reorder import failure_ends, reorder
from cellctl.core.scheduler.schedule import from_lists

CTX = Context(job="J", tasks=frozenset({"H", "K", "W", "L"}), preds={"W": frozenset({"H"})},
              human_time={"H": 20.0, "K": 20.0, "W": 10.0}, robot_time={"W": 15.0, "L": 30.0})
EX = Execution(schedule=from_lists([["K"]], [["W", "L"]]), human="H")
L_FIRST = from_lists([["K"]], [["L", "W"]])


def test_the_failure_ends_as_worked_by_hand():
    assert estimated_end(EX, CTX, EX.schedule, 1.0, 6.5) == 51.5
    assert estimated_end(EX, CTX, L_FIRST, 1.0, 6.5) == 45.0
    # the current orders' W failing ends when the human has done it after K: 36.5, and the
    # job's end is the later one
    assert failure_ends(EX, CTX, EX.schedule, 1.0, 6.5, 0.0, {}) == {"W": 51.5}
    assert failure_ends(EX, CTX, L_FIRST, 1.0, 6.5, 0.0, {}) == {"W": 55.0}
    # the chain that waits for the failed task follows it
    assert failure_ends(EX, CTX, L_FIRST, 1.0, 6.5, 0.0, {"W": 7.0}) == {"W": 62.0}


def test_idle_time_absorbs_the_hand_over():
    """The human idle 10-30 (B waits for the robot's X): a failure of R at 10 costs R's 6 s
    inside that gap, 10-16, and the human's B still ends the job at 40."""
    ctx = Context(job="J", tasks=frozenset({"A", "B", "R", "X"}), preds={"B": frozenset({"X"})},
                  human_time={"A": 10.0, "B": 10.0, "R": 6.0},
                  robot_time={"R": 10.0, "X": 20.0})
    ex = Execution(schedule=from_lists([["A", "B"]], [["R", "X"]]))
    assert estimated_end(ex, ctx, ex.schedule, 1.0, 0.0) == 40.0
    # X is robot only: only R could be handed over
    assert failure_ends(ex, ctx, ex.schedule, 1.0, 0.0, 0.0, {}) == {"R": 40.0}
    # with B 25 s, 10-30 is still idle: R's 6 s fit, the job's end stays 55
    long_b = Context(job="J", tasks=ctx.tasks, preds=ctx.preds,
                     human_time={"A": 10.0, "B": 25.0, "R": 6.0}, robot_time=ctx.robot_time)
    assert failure_ends(ex, long_b, ex.schedule, 1.0, 0.0, 0.0, {}) == {"R": 55.0}
    # but a 26-s R (no gap left for 6 of it) pushes B: 40 + 26 - 20
    long_r = Context(job="J", tasks=ctx.tasks, preds=ctx.preds,
                     human_time={"A": 10.0, "B": 10.0, "R": 26.0}, robot_time=ctx.robot_time)
    assert failure_ends(ex, long_r, ex.schedule, 1.0, 0.0, 0.0, {}) == {"R": 46.0}


def test_an_order_whose_failure_costs_less_than_it_saves_is_taken():
    new = reorder(EX, CTX, 1.0, 6.5, 0.0)
    assert new.schedule.level(Agent.ROBOT, 0) == ("L", "W")
    assert new.schedule.level(Agent.HUMAN, 0) == ("K",)
    moved = critical_first(EX, CTX, 1.0, 6.5)
    assert moved.schedule.level(Agent.ROBOT, 0) == ("L", "W")


def test_an_order_whose_failure_costs_more_than_it_saves_is_refused():
    assert estimated_end(EX, CTX, EX.schedule, 1.0, 1.0) == 46.0
    assert estimated_end(EX, CTX, L_FIRST, 1.0, 1.0) == 45.0
    assert failure_ends(EX, CTX, L_FIRST, 1.0, 1.0, 0.0, {}) == {"W": 55.0}
    assert reorder(EX, CTX, 1.0, 1.0, 0.0) is EX
    assert critical_first(EX, CTX, 1.0, 1.0) is EX


def test_safe_weighs_the_failure_against_the_saving():
    # loss 3.5 against 6.5 saved: safe; 9 against 1: not (failure.ODDS is below 9)
    assert failure.safe({"W": 55.0}, {"W": 51.5}, 51.5, 45.0)
    assert failure.ODDS < 9 and not failure.safe({"W": 55.0}, {"W": 46.0}, 46.0, 45.0)
    # a failure that ends no later than the current orders would costs nothing
    assert failure.safe({"W": 51.5}, {"W": 30.0}, 51.5, 51.0)
    # the cost is counted from the current orders' own failure end where that is later
    saved = 51.5 - 45.0
    assert failure.safe({"W": 59.0 + failure.ODDS * saved - 0.1}, {"W": 59.0}, 51.5, 45.0)
    assert not failure.safe({"W": 59.0 + failure.ODDS * saved + 0.1}, {"W": 59.0}, 51.5, 45.0)
