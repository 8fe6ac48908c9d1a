"""The plan's pause made visible (DESIGN §3.4 last bullet, §6): a timeline entry, rest time
(`rest = "plan"`: the rest at the real metrics is test_rest_real.py's).

Hand-worked on the small cell: level 1 H1 (human, 20 s) and A (robot, 10 s), level 2 B
(human, 6 s) and R1 (robot, 8 s): the level loads end at 28 s; a plan with c = 40 s holds a
12 s pause, so the job ends at 40 and the human rests from the end of the work to 40.
"""

from __future__ import annotations

from dataclasses import replace

import pytest
from exec_cases import sibling

from cellctl.core.model import SchedulerConfig
from cellctl.runtime.sim.simulate import fixed_planner, simulate

make_plan = sibling("conftest").make_plan


def _plan(cell, c: float):
    return replace(make_plan(cell, "J", [["H1"], ["B"]], [["A"], ["R1"]]), cycle_time=c)


@pytest.mark.parametrize(("policy", "work_end"), [
    (None, 28.0),  # plain: R1 20-28 in level 2
    (SchedulerConfig("fill", True), 26.0),  # R1 goes ahead at 10 (10-18), B 20-26
])
def test_the_pause_is_a_timeline_entry_and_rest_time(small_cell, policy, work_end):
    cell = replace(small_cell, scheduler=replace(policy or small_cell.scheduler, rest="plan"))
    run = simulate(cell, planner=fixed_planner({"J": _plan(small_cell, 40.0)}),
                   reschedule=policy is not None)
    (job,) = run.result["jobs"]
    pauses = [e for e in job["timeline"] if e["outcome"] == "pause"]
    assert pauses == [{"task": "pause", "agent": "human", "level": 2, "start": work_end,
                       "end": 40.0, "outcome": "pause"}]
    assert job["makespan"] == pytest.approx(40.0)
    # the pause is rest, not work: the human worked 26 s of 40, the robot 18 s
    assert job["idle"] == {"human": pytest.approx(14.0), "robot": pytest.approx(22.0)}


def test_no_pause_entry_when_the_plan_has_none(small_cell):
    run = simulate(small_cell, planner=fixed_planner({"J": _plan(small_cell, 28.0)}),
                   reschedule=False)
    (job,) = run.result["jobs"]
    assert all(e["outcome"] != "pause" for e in job["timeline"])
    assert job["makespan"] == pytest.approx(28.0)

