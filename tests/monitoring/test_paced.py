"""The paced estimate (DESIGN §3.6, §9): the prior scaled by the operator's pace on the tasks
they finished, learnt by the scan from each human task that ends done."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from cellctl.core.cellfile import load_cell, parse_cell
from cellctl.core.monitoring.remaining import OperatorPace, remaining
from cellctl.core.scenario import Scenario
from cellctl.monitoring import ElapsedMonitor, ProgressMonitor
from cellctl.runtime.sim.simulate import simulate


def test_pace_is_the_geometric_mean_of_real_over_nominal() -> None:
    pace = OperatorPace()
    assert pace.value == 1.0
    pace.done(10.0, 15.0)  # 1.5
    pace.done(10.0, 20.0)  # 2.0
    assert pace.value == pytest.approx(math.sqrt(3.0))  # sqrt(1.5 * 2)
    pace.done(10.0, 0.0)  # no duration: nothing learnt
    assert pace.count == 2


def test_a_wild_reading_is_clamped() -> None:
    pace = OperatorPace()
    pace.done(10.0, 100.0)  # 10x nominal: a task left on the bench, not the operator's pace
    assert pace.value == pytest.approx(2.0)


def test_paced_scales_the_prior_only() -> None:
    # below 5 % progress only the prior answers: (1 - 0.02) * 10 s * 1.5
    assert remaining("paced", progress=0.02, elapsed=0.3, nominal=10.0, pace=1.5) \
        == pytest.approx(14.7)
    # the same with the pace unknown is the weighted estimate
    assert remaining("paced", progress=0.5, elapsed=6.0, nominal=10.0) == pytest.approx(
        remaining("weighted", progress=0.5, elapsed=6.0, nominal=10.0))
    # the other methods never read the pace
    for m in ("rate", "nominal", "weighted"):
        assert remaining(m, progress=0.5, elapsed=6.0, nominal=10.0, pace=1.7) == \
            remaining(m, progress=0.5, elapsed=6.0, nominal=10.0)


def test_progress_monitor_learns_from_finished_tasks() -> None:
    mon = ProgressMonitor(lambda task: 0.02, method="paced")
    assert mon.remaining("T5", 10.0, 0.2) == pytest.approx(9.8)
    mon.task_done("T1", 10.0, 15.0)
    assert mon.remaining("T5", 10.0, 0.2) == pytest.approx(14.7)
    ElapsedMonitor().task_done("T1", 10.0, 15.0)  # the face every monitor has


def test_the_scan_feeds_each_human_task_done(paper_cell_path) -> None:  # noqa: ANN001
    """Over a simulated shift the pace is the geometric mean of the human's real durations
    over nominal, read back from the shift's own timeline."""
    cell = load_cell(paper_cell_path)
    cell = replace(cell, monitoring=replace(cell.monitoring, remaining="paced"))
    run = simulate(cell, Scenario(human_durations={"T7": 30.0, "T5": 12.0}))
    done = [e for j in run.result["jobs"] for e in j["timeline"]
            if e["agent"] == "human" and e["outcome"] == "done"]
    ratios = [(e["end"] - e["start"]) / cell.tasks[e["task"]].human.time for e in done]
    assert isinstance(run.monitor, ProgressMonitor)
    assert run.monitor.pace.count == len(done) > 0
    geo = math.exp(sum(math.log(min(2.0, max(0.5, r))) for r in ratios) / len(ratios))
    assert run.monitor.pace.value == pytest.approx(geo)
    assert run.monitor.pace.value > 1.0  # T7 took 30 s, twice its nominal


def test_paced_is_the_default_and_refused_names_are_named() -> None:
    doc = {"tasks": {"T1": {"human": {"time": 5}}}, "jobs": {"J1": {"tasks": ["T1"]}}}
    assert parse_cell(doc).monitoring.remaining == "paced"
    assert parse_cell({**doc, "monitoring": {"remaining": "paced"}}).monitoring.remaining \
        == "paced"
    with pytest.raises(Exception, match="monitoring.remaining"):
        parse_cell({**doc, "monitoring": {"remaining": "guess"}})
