"""core/score.py, worked by hand on the paper's cell (DESIGN §3.1).

J1 with the paper's plan S_H={[T7,T8,T5],[T9]}, S_R={[T3,T4,T6],[T1,T2]}: level 1 lasts
max(25+25+10, 12+12+25) = 60 s, level 2 max(25, 12+12) = 25 s, c = 85; costs 2.0 (human) +
0.9 (robot), t_Amax = 25: objective 2.9 + 85/25 = 6.3; K_av = 10*9/85.

J2 from K0 = 1.709 over 79 s with the human on T3 then T5 (robot: T4, then T1, T2, T6): the
loads give c = 15 + 49 = 64, but the weight needs (79*1.709 + 90) / 1.1 - 79 = 125.555 s: the
pause adds 61.555 s to the last level, the metric sits on its bound, objective
(1.2 + 0.8) + 125.555/25 = 7.0222.
"""

from __future__ import annotations

import pytest

from cellctl.core.assignment.instance import build_instance
from cellctl.core.cellfile import load_cell
from cellctl.core.jobquality import initial_state
from cellctl.core.model import Plan
from cellctl.core.scheduler.given import given_plan
from cellctl.core.score import evaluate, planned_pause_end
from cellctl.examples import PAPER_CELL

NEED = (79 * 1.709 + 90) / 1.1 - 79  # 125.555 s


@pytest.fixture(scope="module")
def cell():
    return load_cell(PAPER_CELL)


def test_the_papers_j1_plan(cell):
    levels, objective, metrics = evaluate(build_instance(cell, "J1"), [
        (("T7", "T8", "T5"), ("T3", "T4", "T6")), (("T9",), ("T1", "T2"))])
    assert [lv.cycle_time for lv in levels] == [60.0, 25.0]
    assert objective == pytest.approx(6.3)
    assert metrics["weight"].value == pytest.approx(90 / 85)


def test_an_average_metric_over_its_bound_gets_the_pause(cell):
    inst = build_instance(cell, "J2", initial_state({"weight": 1.709}, 79.0))
    groups = [(("T3",), ("T4",)), (("T5",), ("T1", "T2", "T6"))]
    levels, objective, metrics = evaluate(inst, groups)
    assert NEED == pytest.approx(125.555, abs=1e-3)
    assert [lv.cycle_time for lv in levels] == [15.0, pytest.approx(49 + NEED - 64)]
    assert metrics["weight"].value == pytest.approx(1.1)
    assert objective == pytest.approx(2.0 + NEED / 25)
    plain = evaluate(inst, groups, pause=False)
    assert [lv.cycle_time for lv in plain.levels] == [15.0, 49.0]
    assert plain.metrics["weight"].value == pytest.approx((79 * 1.709 + 90) / (79 + 64))


def test_empty_levels_are_dropped(cell):
    levels, objective, _ = evaluate(build_instance(cell, "J2"), [
        ((), ()), (("T3",), ("T4",)), ((), ()), ((), ("T1", "T2", "T5", "T6"))])
    assert [lv.cycle_time for lv in levels] == [15.0, 74.0]
    assert objective == pytest.approx(0.4 + 0.1 * 3 + 0.5 * 2 + 89 / 25)


def _plan(levels, c) -> Plan:
    return Plan(job="J2", status="optimal", objective=None, cycle_time=c, levels=levels,
                metrics={}, solver="hand", solve_time_s=0.0, gap=0.0)


def test_the_pause_end_is_the_planned_c_above_the_loads(cell):
    inst = build_instance(cell, "J2", initial_state({"weight": 1.709}, 79.0))
    groups = [(("T3",), ("T4",)), (("T5",), ("T1", "T2", "T6"))]
    paused = evaluate(inst, groups).levels
    assert planned_pause_end(_plan(paused, sum(lv.cycle_time for lv in paused)),
                             cell) == pytest.approx(NEED)
    plain = evaluate(inst, groups, pause=False).levels
    assert planned_pause_end(_plan(plain, 64.0), cell) is None


def test_a_given_plan_is_scored_as_written(cell):
    state = initial_state({"weight": 1.709}, 79.0)
    p = given_plan(cell, "J2", [["T3"], ["T5"]], [["T4"], ["T1", "T2", "T6"]], state)
    assert p.cycle_time == 64.0 and p.objective == pytest.approx(2.0 + 64 / 25)
    assert p.metrics["weight"].value == pytest.approx((79 * 1.709 + 90) / 143)
    assert planned_pause_end(p, cell) is None
