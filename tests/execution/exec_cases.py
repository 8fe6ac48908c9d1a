"""Random cells with a valid hand-built plan and a durations scenario (hypothesis strategy).

Plans are built directly (a valid level assignment of a random precedence graph) so that the
properties do not depend on the MILP's speed. Durations are multiples of the scan period, so
that the only difference between two runs is the scheduling, not the scan quantisation.
"""

from __future__ import annotations

from typing import Any

from hypothesis import strategies as st

from cellctl.core.cellfile import parse_cell
from cellctl.core.model import Agent, Cell, Plan
from cellctl.core.scenario import Scenario, parse_scenario
from cellctl.core.score import cell_time, nominal_levels

SCAN_MS = 250
EPS = 1e-6


@st.composite
def cases(draw: Any, slower_only: bool = False, robot_slower: bool = False
          ) -> tuple[Cell, Plan, Scenario]:
    """slower_only: the human never faster than nominal, the robot nominal; robot_slower: the
    robot too is slower than nominal on some tasks (at most twice: no timeout)."""
    n = draw(st.integers(2, 7))
    names = [f"T{i + 1}" for i in range(n)]
    tasks: dict[str, Any] = {}
    preds: dict[str, list[str]] = {}
    for i, t in enumerate(names):
        who = draw(st.sampled_from(["both", "both", "human", "robot"]))
        spec: dict[str, Any] = {"loads": {"w": draw(st.integers(0, 3))}}
        spec["human"] = ({"time": draw(st.integers(1, 24)) / 2, "cost": 0.4}
                         if who != "robot" else {"able": False})
        spec["robot"] = ({"time": draw(st.integers(1, 24)) / 2, "cost": 0.1}
                         if who != "human" else {"able": False})
        preds[t] = [p for p in names[:i] if draw(st.booleans()) and draw(st.booleans())]
        if preds[t]:
            spec["after"] = preds[t]
        tasks[t] = spec
    data = {"cell": {"name": "random", "scan_period_ms": SCAN_MS},
            "metrics": [{"name": "w", "kind": "average", "bound": 5.0}],
            "tasks": tasks, "jobs": {"J": {"tasks": names}}, "shift": {"jobs": ["J"]}}
    cell = parse_cell(data)
    # a valid plan: each task at least one level after its predecessors, an able agent
    level: dict[str, int] = {}
    for t in names:
        level[t] = max((level[p] + 1 for p in preds[t]), default=0) + draw(st.integers(0, 1))
    n_levels = max(level.values()) + 1
    lv_h: list[list[str]] = [[] for _ in range(n_levels)]
    lv_r: list[list[str]] = [[] for _ in range(n_levels)]
    for t in draw(st.permutations(names)):
        able = [a for a in (Agent.HUMAN, Agent.ROBOT) if cell.tasks[t].able(a)]
        agent = draw(st.sampled_from(able))
        (lv_h if agent is Agent.HUMAN else lv_r)[level[t]].append(t)
    levels = nominal_levels(cell_time(cell), list(zip(lv_h, lv_r, strict=True)))
    plan = Plan(job="J", status="optimal", objective=None,
                cycle_time=sum(lv.cycle_time for lv in levels), levels=levels,
                metrics={}, solver="hand", solve_time_s=0.0, gap=0.0)
    factors = [1.0, 1.5, 2.0, 2.5, 3.0] if slower_only else [0.5, 1.0, 1.5, 2.0]
    hd = {t: cell.tasks[t].time(Agent.HUMAN) * draw(st.sampled_from(factors))
          for t in names if cell.tasks[t].able(Agent.HUMAN)}
    robot_factors = [1.0, 1.5, 2.0] if robot_slower else None if slower_only \
        else [0.5, 1.0, 1.5]
    rd = {} if robot_factors is None else {
        t: cell.tasks[t].time(Agent.ROBOT) * draw(st.sampled_from(robot_factors))
        for t in names if cell.tasks[t].able(Agent.ROBOT)}
    scenario = parse_scenario({"human": {"durations": hd}, "robot": {"durations": rd}}, cell)
    return cell, plan, scenario


@st.composite
def robot_overrun_cases(draw: Any) -> tuple[Cell, Plan, Scenario]:
    """Two levels where the robot's last task of level 1 overruns while the human works on.

    The human's level-1 load leaves room (at nominal) for some of the robot's level-2 tasks, so
    Reschedule has something to pull in while the robot is still busy; the robot then takes up
    to twice its nominal time on that task (below the timeout), the human up to twice theirs.
    """
    h1 = [draw(st.integers(4, 40)) / 2 for _ in range(draw(st.integers(1, 2)))]
    r1 = [draw(st.integers(2, 20)) / 2 for _ in range(draw(st.integers(1, 2)))]
    r2 = [draw(st.integers(2, 16)) / 2 for _ in range(draw(st.integers(1, 3)))]
    h2 = [draw(st.integers(2, 30)) / 2 for _ in range(draw(st.integers(0, 2)))]
    extra = draw(st.integers(0, 20)) / 2
    h1[-1] += max(0.0, sum(r1) + min(r2) + extra - sum(h1))  # room for a pull at nominal
    tasks: dict[str, Any] = {}
    human_l: list[list[str]] = [[], []]
    robot_l: list[list[str]] = [[], []]
    for lv, side, times in ((0, "H", h1), (0, "R", r1), (1, "R", r2), (1, "H", h2)):
        for k, t in enumerate(times):
            name = f"{side}{lv + 1}{k + 1}"
            mine = {"time": t, "cost": 0.1}
            if side == "H":
                tasks[name] = {"human": mine, "robot": {"able": False}}
                human_l[lv].append(name)
            else:
                tasks[name] = {"robot": mine, "human": {"able": False}}
                robot_l[lv].append(name)
    names = list(tasks)
    data = {"cell": {"name": "overrun", "scan_period_ms": SCAN_MS},
            "metrics": [{"name": "w", "kind": "summed", "bound": 100.0}],
            "tasks": tasks, "jobs": {"J": {"tasks": names}}, "shift": {"jobs": ["J"]}}
    cell = parse_cell(data)
    levels = nominal_levels(cell_time(cell), list(zip(human_l, robot_l, strict=True)))
    plan = Plan(job="J", status="optimal", objective=None,
                cycle_time=sum(lv.cycle_time for lv in levels), levels=levels,
                metrics={}, solver="hand", solve_time_s=0.0, gap=0.0)
    last = robot_l[0][-1]
    rd = {last: cell.tasks[last].time(Agent.ROBOT) * draw(st.sampled_from([1.25, 1.5, 2.0]))}
    hd = {t: cell.tasks[t].time(Agent.HUMAN) * draw(st.sampled_from([1.0, 1.5, 2.0]))
          for t in human_l[0] + human_l[1]}
    scenario = parse_scenario({"human": {"durations": hd}, "robot": {"durations": rd}}, cell)
    return cell, plan, scenario


def sibling(name: str) -> Any:
    """A module of this directory under a name of its own: tests/planning has a conftest and
    a test_properties too, and whichever is imported first by its bare name would win."""
    import importlib.util
    from pathlib import Path

    spec = importlib.util.spec_from_file_location(f"execution_{name}",
                                                  Path(__file__).with_name(f"{name}.py"))
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod
