"""The agents' loads bound (loads.py) against the brute force and an enumeration of its own."""

from __future__ import annotations

import dataclasses
import itertools
import time

import pytest
from brute import brute_force
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from strategies import small_cells, states

import cellctl.core.assignment.loads as loads
from cellctl.core.assignment.instance import Instance, build_instance
from cellctl.core.model import Agent

_SETTINGS = settings(max_examples=80, deadline=None,
                     suppress_health_check=[HealthCheck.too_slow,
                                            HealthCheck.function_scoped_fixture])


def _enumerated(inst: Instance) -> float:
    """min over every assignment of costs + max(human work, robot work) / t_Amax."""
    best = float("inf")
    for agents in itertools.product(*(inst.agents(i) for i in inst.tasks)):
        cost = sum(inst.cost[a, i] for a, i in zip(agents, inst.tasks, strict=True))
        h = sum(inst.time[a, i] for a, i in zip(agents, inst.tasks, strict=True)
                if a is Agent.HUMAN)
        r = sum(inst.time[a, i] for a, i in zip(agents, inst.tasks, strict=True)
                if a is Agent.ROBOT)
        best = min(best, cost + max(h, r) / inst.t_amax)
    return best


@_SETTINGS
@given(data=st.data())
def test_the_bound_is_below_the_optimum(data: st.DataObject) -> None:
    """Metrics, elapsed shift time, infeasible cells: never above the brute force's optimum,
    with or without the optimum given as the known plan."""
    cell = data.draw(small_cells(max_tasks=7))
    state = data.draw(states(cell))
    inst = build_instance(cell, "J", state)
    expected = brute_force(cell, "J", state)
    far = time.perf_counter() + 60
    bound = loads.load_bound(inst, None, far)
    if expected is None:
        return
    assert bound <= expected[0] + 1e-9
    assert loads.load_bound(inst, expected[0], far) <= expected[0] + 1e-9


@_SETTINGS
@given(data=st.data())
def test_without_metrics_it_is_the_two_agent_split_exactly(data: st.DataObject) -> None:
    cell = data.draw(small_cells(max_tasks=7))
    inst = dataclasses.replace(build_instance(cell, "J", None), metrics=())
    assert loads.load_bound(inst, None, time.perf_counter() + 60) == pytest.approx(
        _enumerated(inst), abs=1e-6)


@_SETTINGS
@given(data=st.data(), scale=st.sampled_from([0.37, 1.13, 2.71]))
def test_off_grid_times_and_a_coarse_grid_stay_below(monkeypatch: pytest.MonkeyPatch,
                                                     data: st.DataObject,
                                                     scale: float) -> None:
    """Times with no common step, and too few grid cells for them: floored, still a bound."""
    monkeypatch.setattr(loads, "MAX_CELLS", 7)
    cell = data.draw(small_cells(max_tasks=7))
    inst = build_instance(cell, "J", None)
    inst = dataclasses.replace(inst, metrics=(), time={k: v * scale for k, v in inst.time.items()})
    assert loads.load_bound(inst, None, time.perf_counter() + 60) <= _enumerated(inst) + 1e-9


def test_a_hand_worked_job() -> None:
    """Three tasks of 10 s either agent can do, free of cost, and one of 20 s only the human
    can do: 50 s of work in whole tasks leaves one agent 30 s at best, so the bound is
    30 / t_Amax = 1.5 (t_Amax = 20); the precedence does not enter."""
    time_ = {(a, t): 10.0 for t in ("A", "B", "C") for a in (Agent.HUMAN, Agent.ROBOT)}
    time_[Agent.HUMAN, "D"] = 20.0
    cost = {k: 0.0 for k in time_}
    inst = Instance(job="J", tasks=("A", "B", "C", "D"), time=time_, cost=cost, load={},
                    edges=(("A", "B"),))
    assert loads.load_bound(inst, None, time.perf_counter() + 60) == pytest.approx(
        30.0 / 20.0)


def test_past_the_deadline_there_is_no_bound() -> None:
    inst = Instance(job="J", tasks=("A",), time={(Agent.HUMAN, "A"): 5.0},
                    cost={(Agent.HUMAN, "A"): 1.0}, load={}, edges=())
    assert loads.load_bound(inst, None, time.perf_counter() - 1.0) == 0.0
