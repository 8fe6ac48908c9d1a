"""The charts: queued, logged, exceptions caught, drawn as the machine that runs."""

from __future__ import annotations

import logging
import re

import pytest
import structlog
from structlog.testing import capture_logs

from cellctl.core.model import Agent
from statecharts.base import Chart, ChartError
from statecharts.cell import CellChart
from statecharts.commands import Notify, RobotCommand, ShowTask, TaskEnded, TaskStarted
from statecharts.human import HumanChart
from statecharts.robot import RobotChart


def test_every_machine_queues_its_events(paper_cell):
    """Queued processing (DESIGN §11); the states and each trigger's transitions are checked
    from the machine in test_chart_transitions.py."""
    for chart in (HumanChart(), RobotChart(), CellChart(paper_cell)):
        assert chart.machine.has_queue


def test_robot_chart_reassign_abort_then_home():
    r = RobotChart()
    r.begin()
    r.execute(task="T2", level=1)
    r.abort(why="reassign")
    r.home()  # the cell's HomeRobot: implied by the abort, ignored while aborting
    assert r.state == "aborting"
    r.aborted(time=3.0)
    assert r.state == "homing"
    r.homed(time=8.0)
    assert r.ready
    out = r.drain()
    assert [type(c) for c in out] == [RobotCommand, TaskStarted, RobotCommand, TaskEnded,
                                      RobotCommand, TaskStarted, TaskEnded]
    assert [c.code for c in out if isinstance(c, RobotCommand)] == ["execute", "abort", "home"]
    ends = [c for c in out if isinstance(c, TaskEnded)]
    assert [(c.task, c.outcome, c.time) for c in ends] == [("T2", "aborted", 3.0),
                                                           ("home", "home", 8.0)]


def test_robot_chart_failure_waits_for_the_cells_decision():
    r = RobotChart()
    r.begin()
    r.execute(task="T3")
    r.failed(fault="fault code 1", time=2.0)
    assert r.state == "failed" and not r.ready
    notes = [c.message for c in r.drain() if isinstance(c, Notify)]
    assert [(m.source, m.kind, m.task, m.why) for m in notes] == [
        (Agent.ROBOT, "delegate", "T3", "fault code 1")]
    r.halt()
    assert r.state == "halted"


def test_human_chart_forwards_presses_and_shows_tasks():
    h = HumanChart()
    h.begin()
    h.assign(task="T7", level=0)
    h.press(kind="done", task=None, time=25.0)
    assert h.state == "working"  # only the cell's directive ends the task
    h.finish(task="T7", time=25.0)
    out = h.drain()
    assert [c.task for c in out if isinstance(c, ShowTask)] == [None, "T7", None]
    (note,) = [c for c in out if isinstance(c, Notify)]
    assert note.message.kind == "done" and note.message.time == 25.0


def test_a_failing_callback_goes_to_the_exception_hook():
    r = RobotChart()
    r.begin()
    r.execute()  # no task given: the callback raises KeyError
    errors = [c for c in r.drain() if isinstance(c, ChartError)]
    assert len(errors) == 1 and "KeyError" in str(errors[0])
    assert r.errors


def test_every_transition_is_logged_with_job_level_task_agent():
    structlog.configure(wrapper_class=structlog.make_filtering_bound_logger(logging.INFO))
    try:
        with capture_logs() as logs:
            r = RobotChart()
            r.job, r.level = "J1", 0
            r.begin()
            r.execute(task="T3", level=0)
            r.finished(time=12.0)
    finally:
        structlog.configure(wrapper_class=structlog.make_filtering_bound_logger(logging.WARNING))
    moves = [e for e in logs if e["event"] == "transition"]
    assert [e["trigger"] for e in moves] == ["begin", "execute", "finished"]
    for e in moves:
        assert {"job", "task", "agent"} <= set(e) and e["agent"] == "robot"
    assert moves[1]["job"] == "J1" and moves[1]["task"] == "T3" and moves[1]["level"] == 1


class _Relay(Chart):
    """A two-step chart whose first transition triggers the second from inside a callback."""

    NAME = "relay"
    INITIAL = "a"
    STATES = ["a", "b", "c"]
    TRANSITIONS = [{"trigger": "go", "source": "a", "dest": "b", "after": "kick"},
                   {"trigger": "on", "source": "b", "dest": "c", "after": "seen"}]

    def kick(self, event):
        self.on()
        self.state_after_kick = self.state  # queued: `on` waits until `go` has finished

    def seen(self, event):
        self.order.append("on done")


def test_events_raised_in_a_callback_are_queued():
    r = _Relay()
    r.order = []
    r.go()
    assert r.state_after_kick == "b"  # not yet c: processed after the current transition
    assert r.state == "c" and r.order == ["on done"]


def test_a_chart_exception_puts_the_simulated_cell_in_fault(paper_cell, paper_j1, monkeypatch):
    """The hook turns a failing callback into ChartError; the runner faults the cell with it."""
    from cellctl.runtime.sim.simulate import fixed_planner, simulate

    def broken(self, event):
        raise RuntimeError("display driver unplugged")

    monkeypatch.setattr(HumanChart, "show_task", broken)
    run = simulate(paper_cell, planner=fixed_planner({"J1": paper_j1}), max_time_s=1000.0)
    assert not run.ok
    fault = run.result["shift"]["fault"]
    assert "human chart" in fault and "display driver unplugged" in fault


def test_a_whole_shift_logs_every_transition_with_job_level_task_agent(paper_cell, paper_j1,
                                                                       plan_of):
    from cellctl.runtime.sim.simulate import fixed_planner, simulate

    j2 = plan_of(paper_cell, "J2", [["T3"], ["T1", "T2"]], [["T4"], ["T5", "T6"]])
    structlog.configure(wrapper_class=structlog.make_filtering_bound_logger(logging.INFO))
    try:
        with capture_logs() as logs:
            run = simulate(paper_cell, planner=fixed_planner({"J1": paper_j1, "J2": j2}))
    finally:
        structlog.configure(wrapper_class=structlog.make_filtering_bound_logger(logging.WARNING))
    assert run.ok
    moves = [e for e in logs if e["event"] == "transition"]
    assert {e["chart"] for e in moves} == {"human", "robot", "cell"}
    for e in moves:
        assert {"job", "level", "task", "agent"} <= set(e), e
    # during the jobs every agent transition names its job, its level and its agent
    working = [e for e in moves if e["chart"] != "cell" and e["trigger"] in
               ("assign", "execute", "finish", "finished")]
    assert len(working) == 2 * (9 + 6)  # a start and an end per task
    for e in working:
        assert e["job"] in ("J1", "J2") and e["level"] in (1, 2) and e["task"]
        assert e["agent"] == e["chart"]


_ID = r"[A-Za-z][A-Za-z0-9_]*"
_LINE = {
    "start": re.compile(rf"^\s*\[\*\] --> ({_ID})$"),
    "state": re.compile(rf'^\s*state "([^"\n]+)" as ({_ID})$'),
    "open": re.compile(rf"^\s*state ({_ID}) \{{$"),
    "close": re.compile(r"^\s*\}$"),
    "edge": re.compile(rf"^\s*({_ID}) --> ({_ID}) : ([^:\n\"]+)$"),
}
_KEYWORDS = {"state", "note", "direction", "end", "class", "classDef", "style"}


def _parse_mermaid(text: str) -> set[tuple[str, str, str]]:
    """Check the stateDiagram-v2 subset we print, line by line; return (src, dest, trigger).

    Front matter, one header, state declarations (plain or composite, braces balanced, ids
    unique and no keywords), an initial arrow per block naming a state of that block, and
    transitions between declared states with a plain label.
    """
    lines = text.splitlines()
    assert lines[:3] == ["---", lines[1], "---"] and lines[1].startswith("title: ")
    assert lines[3] == "stateDiagram-v2"
    declared: set[str] = set()
    blocks: list[set[str]] = [set()]
    starts: list[list[str]] = [[]]
    edges = set()
    for ln in lines[4:]:
        kind, m = next(((k, r.match(ln)) for k, r in _LINE.items() if r.match(ln)),
                       (None, None))
        assert m is not None, f"not Mermaid stateDiagram-v2: {ln!r}"
        if kind in ("state", "open"):
            sid = m.group(2) if kind == "state" else m.group(1)
            assert sid not in declared and sid not in _KEYWORDS, sid
            declared.add(sid)
            blocks[-1].add(sid)
            if kind == "open":
                blocks.append(set())
                starts.append([])
        elif kind == "close":
            assert len(blocks) > 1, "unbalanced }"
            inner, first = blocks.pop(), starts.pop()
            assert len(first) == 1 and first[0] in inner
        elif kind == "start":
            starts[-1].append(m.group(1))
        else:
            src, dest, label = m.groups()
            edges.add((src, dest, label.split()[0]))
    assert len(blocks) == 1 and len(starts[0]) == 1 and starts[0][0] in blocks[0]
    for src, dest, _ in edges:
        assert src in declared and dest in declared, (src, dest)
    return edges


@pytest.mark.parametrize("name", ["human", "robot", "cell"])
def test_cellctl_diagram_is_valid_mermaid_of_the_machine_that_runs(name, paper_cell):
    from click.testing import CliRunner

    from cellctl.cli import cli

    res = CliRunner().invoke(cli, ["diagram", name])
    assert res.exit_code == 0
    drawn = _parse_mermaid(res.output)
    chart = {"human": HumanChart, "robot": RobotChart,
             "cell": lambda: CellChart(paper_cell)}[name]()
    running = {(src, t.dest or src, trigger)
               for trigger, ev in chart.machine.events.items()
               for src, ts in ev.transitions.items() for t in ts}
    assert drawn == running


def _fenced(markdown: str) -> list[tuple[str, str]]:
    """(heading, body) of each ```mermaid fence; anything else outside fences is an error."""
    out: list[tuple[str, str]] = []
    heading, body = None, None
    for ln in markdown.splitlines():
        if body is not None:
            if ln == "```":
                out.append((heading, "\n".join(body) + "\n"))
                body = None
            else:
                body.append(ln)
        elif ln == "```mermaid":
            body = []
        elif ln.startswith("#"):
            heading = ln.lstrip("#").strip()
        else:
            assert ln == "", f"stray text outside the fences: {ln!r}"
    assert body is None, "unclosed fence"
    return out


def test_cellctl_diagram_without_argument_is_markdown_with_each_chart_fenced():
    from click.testing import CliRunner

    from cellctl.cli import cli

    res = CliRunner().invoke(cli, ["diagram"])
    assert res.exit_code == 0
    blocks = _fenced(res.output)
    assert [h for h, _ in blocks] == ["human chart", "robot chart", "cell chart"]
    for heading, body in blocks:
        _parse_mermaid(body)  # each block on its own is a valid stateDiagram-v2
        one = CliRunner().invoke(cli, ["diagram", heading.split()[0]])
        assert body == one.output  # the same chart as `cellctl diagram NAME`
