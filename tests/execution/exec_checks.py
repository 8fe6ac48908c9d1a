"""Checks shared by the execution properties (test_properties, test_properties_messages,
test_policies): each a plain function over one run, so no test calls another test."""

from __future__ import annotations

from typing import Any

from exec_cases import EPS, cases
from hypothesis import strategies as st

from cellctl.core.model import Agent, Cell, Plan, SchedulerConfig
from cellctl.core.scenario import Scenario, parse_scenario
from cellctl.runtime.sim.simulate import fixed_planner, simulate

HOME_S = 5.0  # the cell's default home_time


def keeps_human_order(policy: SchedulerConfig, reschedule: bool = True) -> bool:
    """Every policy keeps the human's order the plan's but the default, `fill` with the
    look-ahead, whose orders may change (core/scheduler/reorder.py)."""
    return not (reschedule and policy.reschedule == "fill" and policy.lookahead)


@st.composite
def cases_with_messages(draw: Any) -> tuple[Cell, Plan, Scenario]:
    cell, plan, sc = draw(cases())
    names = list(cell.jobs["J"].tasks)
    horizon = sum(max(cell.tasks[t].time(a) for a in Agent if cell.tasks[t].able(a))
                  for t in names)
    events = []
    for _ in range(draw(st.integers(1, 4))):
        kind = draw(st.sampled_from(["delegate", "reassign", "fail"]))
        task = draw(st.sampled_from(names))
        if kind == "fail":
            when: dict[str, Any] = {"on_start": task}
        else:
            when = draw(st.sampled_from([{"at": draw(st.integers(0, int(horizon * 4))) / 4},
                                         {"on_start": draw(st.sampled_from(names))},
                                         {"after_done": draw(st.sampled_from(names))}]))
        ev: dict[str, Any] = {"job": "J", "when": when, "delay": draw(st.integers(0, 8)) / 4,
                              "source": "robot" if kind == "fail" else "human",
                              "message": kind}
        if kind == "fail" or draw(st.integers(0, 3)):
            ev["task"] = task  # else implicit: the human's / the robot's task in hand
        events.append(ev)
    data = {"human": {"durations": dict(sc.human_durations)},
            "robot": {"durations": dict(sc.robot_durations)}, "events": events}
    return cell, plan, parse_scenario(data, cell)


def check_invariants(cell: Cell, plan: Plan, scenario: Scenario, job: dict[str, Any],
                     plan_order: bool = True) -> None:
    """plan_order: the human's tasks in the plan's order (else only the plan's tasks)."""
    tl = job["timeline"]
    assert all(e["outcome"] == "done" for e in tl)  # no messages: nothing aborted
    done = [e["task"] for e in tl]
    assert sorted(done) == sorted(cell.jobs["J"].tasks)  # every task exactly once
    by_task = {e["task"]: e for e in tl}
    for e in tl:
        agent = Agent(e["agent"])
        assert cell.tasks[e["task"]].able(agent)
        want = scenario.duration(cell, e["task"], agent)
        assert abs((e["end"] - e["start"]) - want) < EPS  # durations as the scenario says
    for t in cell.jobs["J"].tasks:  # precedences respected in time
        for p in cell.tasks[t].after:
            assert by_task[p]["end"] <= by_task[t]["start"] + EPS, (p, t)
    for agent in ("human", "robot"):  # one thing at a time
        mine = sorted((e for e in tl if e["agent"] == agent), key=lambda e: e["start"])
        for a, b in zip(mine, mine[1:], strict=False):
            assert a["end"] <= b["start"] + EPS, (a, b)
    # without messages the human does the plan's tasks, in its order unless the policy says
    human = [e["task"] for e in sorted(tl, key=lambda e: e["start"]) if e["agent"] == "human"]
    plan_h = [t for lv in plan.levels for t in lv.human]
    assert human == plan_h if plan_order else sorted(human) == sorted(plan_h)
    assert abs(job["makespan"] - max(e["end"] for e in tl)) < EPS


def check_sound_under_messages(cell: Cell, plan: Plan, scenario: Scenario,
                                reschedule: bool) -> None:
    """Each task done once by an able agent, after its predecessors, one thing at a time
    per agent, for the scenario's duration; every message answered; the only fault a robot
    failure on a task the human cannot do; the human's untouched tasks in the plan's order."""
    run = simulate(cell, scenario, planner=fixed_planner({"J": plan}), reschedule=reschedule,
                   max_time_s=10_000.0)
    (job,) = run.result["jobs"]
    tl = job["timeline"]
    msgs = job["messages"]
    for m in msgs:  # every message answered, refusals with a reason and a panel code
        assert m["result"] in ("accepted", "refused") and m["reason"]
        assert (m["code"] == 0) == (m["result"] == "accepted")
    failed = [e for e in tl if e["outcome"] == "failed"]
    if not run.ok:  # the only way a shift may end: a failure the human cannot take over
        fault = run.result["shift"]["fault"]
        assert "human is not able" in fault, fault
        assert failed and not cell.tasks[failed[-1]["task"]].able(Agent.HUMAN)
    for e in tl:  # able agents, scenario durations
        if e["task"] == "home":
            assert e["agent"] == "robot" and e["outcome"] == "home"
            assert e["end"] - e["start"] <= HOME_S + EPS
            continue
        agent = Agent(e["agent"])
        assert cell.tasks[e["task"]].able(agent), e
        if e["outcome"] == "done":
            want = scenario.duration(cell, e["task"], agent)
            assert abs((e["end"] - e["start"]) - want) < EPS, e
    done = {}
    for e in tl:
        if e["outcome"] == "done":
            assert e["task"] not in done, f"{e['task']} done twice"
            done[e["task"]] = e
    if run.ok:
        assert sorted(done) == sorted(cell.jobs["J"].tasks)
    for e in tl:  # nothing starts before its predecessors are done
        if e["task"] == "home":
            continue
        for p in cell.tasks[e["task"]].after:
            assert p in done and done[p]["end"] <= e["start"] + EPS, (p, e)
    for agent in ("human", "robot"):  # one thing at a time
        mine = sorted((e for e in tl if e["agent"] == agent), key=lambda e: e["start"])
        for a, b in zip(mine, mine[1:], strict=False):
            assert a["end"] <= b["start"] + EPS, (a, b)
    # who does what: the plan, changed only by accepted messages
    moved_to_human = {m["task"] for m in msgs if m["result"] == "accepted"
                      and (m["message"] == "reassign" or m["source"] == "robot")}
    moved_to_robot = {m["task"] for m in msgs if m["result"] == "accepted"
                      and m["source"] == "human" and m["message"] == "delegate"}
    plan_h = [t for lv in plan.levels for t in lv.human]
    plan_r = {t for lv in plan.levels for t in lv.robot}
    for t, e in done.items():
        if e["agent"] == "human":
            assert t in plan_h or t in moved_to_human, e
        else:
            assert t in plan_r or t in moved_to_robot, e
    touched = moved_to_human | moved_to_robot
    human = [e["task"] for e in sorted(done.values(), key=lambda e: e["start"])
             if e["agent"] == "human" and e["task"] not in touched]
    if keeps_human_order(cell.scheduler, reschedule):
        assert human == [t for t in plan_h if t in human]
