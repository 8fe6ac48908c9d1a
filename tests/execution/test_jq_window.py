"""A metric's window (DESIGN §3.2: "Each metric has a window (default: the whole shift)").

Worked by hand on the paper's cell (the weight metric, k = 9 for T5 and T6), window 100 s:

- A: J1's paper run, c = 79 s, the human's T5 takes 15 s: load 15 * 9 = 135 over 79 s, all in
  the window: K = 135 / 79 = 1.709 (the paper's 1.71);
- B: c = 60 s, T5 takes 10 s: load 90. The window holds B whole and the last 40 s of A, so
  40/79 of A's load: K = (90 + 135 * 40 / 79) / 100 = (90 + 68.354) / 100 = 1.58354;
- C: c = 50 s, no weight: the window holds C and the last 50 s of B (50/60 of 90 = 75), A is
  out: K = 75 / 100 = 0.75.
Whole shift instead: (135 + 90) / (79 + 60 + 50) = 225 / 189 = 1.19048.
"""

from __future__ import annotations

from dataclasses import replace

import pytest

from cellctl.core.cellfile import parse_cell
from cellctl.core.jobquality import HumanWork, update_state
from cellctl.core.model import Cell, JobQualityState, MetricState
from cellctl.runtime.service.record import state_from_json, state_to_json
from cellctl.runtime.sim.simulate import fixed_planner, simulate

A = ([HumanWork("T7", 25), HumanWork("T8", 25), HumanWork("T5", 15), HumanWork("T9", 14)], 79.0)
B = ([HumanWork("T5", 10)], 60.0)
C = ([HumanWork("T9", 20)], 50.0)


def _windowed(cell: Cell, window: float | None) -> Cell:
    return replace(cell, metrics=tuple(replace(m, window_s=window) for m in cell.metrics))


def _fold(cell: Cell, jobs, state: JobQualityState | None = None) -> list[JobQualityState]:
    states = [state or JobQualityState()]
    for work, c in jobs:
        states.append(update_state(cell, states[-1], work, c))
    return states[1:]


def test_a_window_cuts_the_oldest_job_in_proportion(paper_cell):
    a, b, c = (s.get("weight") for s in _fold(_windowed(paper_cell, 100.0), [A, B, C]))
    assert a == MetricState(k0=pytest.approx(135 / 79), t_e=79.0, t_m=79.0)
    assert round(a.k0, 2) == 1.71
    assert b.k0 == pytest.approx(1.58354, abs=1e-5) and b.t_e == b.t_m == pytest.approx(100.0)
    assert c.k0 == pytest.approx(0.75) and c.t_m == pytest.approx(100.0)


def test_the_window_keeps_only_the_jobs_that_reach_into_it(paper_cell):
    *_, last = _fold(_windowed(paper_cell, 100.0), [A, B, C])
    assert last.recent["weight"] == ((60.0, 90.0), (50.0, 0.0))  # A is out


def test_no_window_is_the_whole_shift(paper_cell):
    a, b, c = (s.get("weight") for s in _fold(paper_cell, [A, B, C]))
    assert a.k0 == pytest.approx(135 / 79) and round(a.k0, 2) == 1.71  # the paper's check
    assert b.k0 == pytest.approx(225 / 139)
    assert c.k0 == pytest.approx(225 / 189) and c.t_e == c.t_m == pytest.approx(189.0)


def test_a_window_longer_than_the_shift_is_the_whole_shift(paper_cell):
    whole = _fold(paper_cell, [A, B, C])
    wide = _fold(_windowed(paper_cell, 1e6), [A, B, C])
    for s, w in zip(whole, wide, strict=True):
        assert w.get("weight").k0 == pytest.approx(s.get("weight").k0)
        assert w.get("weight").t_m == pytest.approx(s.get("weight").t_m)


def test_the_state_before_the_first_job_counts_as_time_before_it(paper_cell):
    """`plan --k0 weight=1.0 --elapsed 80`, then job B: the window keeps B and 40 of the 80 s
    before it, at K = 1.0: (90 + 40 * 1.0) / 100 = 1.3."""
    start = JobQualityState({"weight": MetricState(k0=1.0, t_e=80.0, t_m=80.0)})
    (b,) = _fold(_windowed(paper_cell, 100.0), [B], start)
    assert b.get("weight").k0 == pytest.approx(1.3)


def test_a_summed_metric_over_a_window():
    """Lifts (summed), window 30 s: jobs of c = 20 s with 2 lifts, then 20 s with 1 lift.
    After the second: 1 + 2 * (10 / 20) = 2 lifts in the window."""
    cell = parse_cell({
        "cell": {"name": "lifts"},
        "metrics": [{"name": "lifts", "kind": "summed", "bound": 10, "window_s": 30}],
        "tasks": {"P": {"human": {"time": 5, "cost": 1}, "loads": {"lifts": 1}}},
        "jobs": {"J": {"tasks": ["P"]}}, "shift": {"jobs": ["J"]}})
    first, second = _fold(cell, [([HumanWork("P", 5)] * 2, 20.0), ([HumanWork("P", 5)], 20.0)])
    assert first.get("lifts").k0 == pytest.approx(2.0)
    assert second.get("lifts").k0 == pytest.approx(2.0) and second.get("lifts").t_m == 30.0


def test_the_journal_keeps_the_window(paper_cell):
    """The record fold and a resume read the state back from JSON: the window survives, and
    a whole-shift metric is still [K0, t_e, t_m]."""
    cell = _windowed(paper_cell, 100.0)
    ab = _fold(cell, [A, B])[-1]
    back = state_from_json(state_to_json(ab))
    assert back == ab
    assert update_state(cell, back, *C) == update_state(cell, ab, *C)
    whole = _fold(paper_cell, [A])[-1]
    assert state_to_json(whole) == {"weight": [135 / 79, 79.0, 79.0]}


def test_the_simulated_shift_uses_the_window(paper_cell, paper_j1, plan_of, scenario_of):
    """J1 with T5 = 15 s really lasts 90 s (test_sim_paper): K = 135 / 90 = 1.5. J2's human
    does no weight task, so after J2 (c2 s) the 100 s window holds J2 and the last 100 - c2 s
    of J1: K = 135 * (100 - c2) / 90 / 100."""
    cell = _windowed(paper_cell, 100.0)
    j2 = plan_of(cell, "J2", [["T3"], ["T1", "T2"]], [["T4"], ["T5", "T6"]])
    run = simulate(cell, scenario_of({"human": {"durations": {"T5": 15.0}}}, cell),
                   planner=fixed_planner({"J1": paper_j1, "J2": j2}))
    first, second = run.result["jobs"]
    assert first["makespan"] == pytest.approx(90.0)
    assert first["metrics"]["weight"] == pytest.approx(1.5, abs=1e-6)
    c2 = second["makespan"]
    assert c2 < 100.0
    expected = 135 * (100 - c2) / 90 / 100
    assert second["metrics"]["weight"] == pytest.approx(expected, abs=1e-5)
    assert run.result["shift"]["metrics"]["weight"] == pytest.approx(expected, abs=1e-5)
    (_, s1), (_, s2) = run.plans_state
    assert s2.get("weight").k0 == pytest.approx(1.5) and s2.get("weight").t_m == 90.0


def test_a_resumed_shift_keeps_the_window(paper_cell, paper_j1, plan_of, scenario_of):
    """The journal's records of a shift cut after J1's end: the resume point plans J2 from
    the same state the chart had, the window's jobs included."""
    from cellctl.runtime.scan.clock import VirtualClock
    from cellctl.runtime.scan.loop import ScanRunner
    from cellctl.runtime.service.record import to_record
    from cellctl.runtime.service.resume import resume_point
    from cellctl.runtime.sim.simulate import scenario_planner
    from cellctl.runtime.sim.world import SimWorld
    from cellctl.runtime.sim.wrist import sim_monitor
    from statecharts.commands import PlanJob

    cell = _windowed(paper_cell, 100.0)
    j2 = plan_of(cell, "J2", [["T3"], ["T1", "T2"]], [["T4"], ["T5", "T6"]])
    sc = scenario_of({"human": {"durations": {"T5": 15.0}}}, cell)
    world = SimWorld(cell, sc)
    runner = ScanRunner(cell, world, VirtualClock(),
                        scenario_planner(sc, fixed_planner({"J1": paper_j1, "J2": j2})),
                        sim_monitor(cell, world))
    records: list[dict] = []
    asked: list[JobQualityState] = []

    def observe(cmd, level):
        if isinstance(cmd, PlanJob):
            asked.append(cmd.state)
        rec = to_record(cmd, level)
        if rec is not None:
            records.append(rec)

    runner.trail.observers.append(observe)
    runner.run()
    cut = next(i for i, r in enumerate(records) if r["kind"] == "plan_asked" and r["job"] == "J2")
    point = resume_point(cell, records[:cut + 1])
    assert point is not None and point.position == 1 and point.plan is None
    assert point.state == asked[1]
    assert point.state.recent["weight"] == ((pytest.approx(90.0), pytest.approx(135.0)),)
