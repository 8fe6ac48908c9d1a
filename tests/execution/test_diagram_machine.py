"""`cellctl diagram NAME` is the machine that runs (DESIGN §11): the drawn Mermaid, parsed
here on its own, has exactly the machine's states (with their nesting and initial states) and
its transitions (source, destination, trigger, guards, internal or not), as the `transitions`
machine holds them — not as the drawer's input lists say."""

from __future__ import annotations

import re
from typing import Any

import pytest
from click.testing import CliRunner

from cellctl.cli import cli
from statecharts.cell import CellChart
from statecharts.human import HumanChart
from statecharts.robot import RobotChart

_ID = r"[A-Za-z][A-Za-z0-9_]*"
_STATE = re.compile(rf'^\s*state "([^"]+)" as ({_ID})$')
_OPEN = re.compile(rf"^\s*state ({_ID}) \{{$")
_START = re.compile(rf"^\s*\[\*\] --> ({_ID})$")
_EDGE = re.compile(rf"^\s*({_ID}) --> ({_ID}) : (\w+)((?: \[[^\]]+\])*)( \(internal\))?$")


def drawn(text: str) -> tuple[dict[str, str | None], dict[str | None, str], set[tuple]]:
    """(state id -> parent id, block -> its initial state, edges) of a stateDiagram-v2."""
    parents: dict[str, str | None] = {}
    initial: dict[str | None, str] = {}
    edges: set[tuple] = set()
    stack: list[str | None] = [None]
    for ln in text.splitlines()[4:]:  # front matter (3 lines) and the header
        if m := _OPEN.match(ln):
            parents[m.group(1)] = stack[-1]
            stack.append(m.group(1))
        elif ln.strip() == "}":
            stack.pop()
        elif m := _STATE.match(ln):
            parents[m.group(2)] = stack[-1]
        elif m := _START.match(ln):
            initial[stack[-1]] = m.group(1)
        elif m := _EDGE.match(ln):
            src, dest, trigger, guards, internal = m.groups()
            gs = tuple(g.strip("[] ") for g in guards.split("]") if g.strip())
            edges.add((src, dest, trigger, gs, bool(internal)))
        else:
            raise AssertionError(f"unexpected line {ln!r}")
    assert stack == [None], "unbalanced braces"
    return parents, initial, edges


def running(machine: Any) -> tuple[dict[str, str | None], dict[str | None, str], set[tuple]]:
    """The same three, read from the live machine (states, nested states, events)."""
    parents: dict[str, str | None] = {}
    initial: dict[str | None, str] = {None: machine.initial}

    def walk(states: Any, parent: str | None) -> None:
        for name, st in states.items():
            sid = name if parent is None else f"{parent}_{name}"
            parents[sid] = parent
            if st.states:
                initial[sid] = f"{sid}_{st.initial}"
                walk(st.states, sid)

    walk(machine.states, None)
    edges = set()
    for trigger, ev in machine.events.items():
        for src, ts in ev.transitions.items():
            for t in ts:
                gs = tuple(c.func if c.target else f"not {c.func}" for c in t.conditions)
                edges.add((src, t.dest or src, trigger, gs, t.dest is None))
    return parents, initial, edges


@pytest.mark.parametrize("name", ["human", "robot", "cell"])
def test_the_drawn_chart_is_the_running_machine(name, paper_cell):
    res = CliRunner().invoke(cli, ["diagram", name])
    assert res.exit_code == 0, res.output
    chart = {"human": HumanChart, "robot": RobotChart,
             "cell": lambda: CellChart(paper_cell)}[name]()
    d_parents, d_initial, d_edges = drawn(res.output)
    r_parents, r_initial, r_edges = running(chart.machine)
    assert d_parents == r_parents
    assert d_initial == r_initial
    assert d_edges == r_edges
    assert set(r_parents) >= set(chart.machine.get_nested_state_names())

