"""Each chart's transitions, read from the running `transitions` machine (its public API:
`get_triggers`, `get_transitions`, `states`), against tables written here from DESIGN §3, §7.1,
§8 and §11 — state by state, not copied from the charts' declarations (which go trigger by
trigger). A renamed trigger, a lost or an extra edge, a guard dropped or a state gone fails here.
"""

from __future__ import annotations

from typing import Any

import pytest

from statecharts.cell import CellChart
from statecharts.human import HumanChart
from statecharts.robot import RobotChart

# state -> {trigger: destinations}; "=" is an internal transition (the state is kept, no exit)
INTERNAL = "="

# The operator is not commanded like a machine (§3): presses are forwarded as M_H without a
# state change; only the cell's directives (assign, finish, withdraw) move the human's state.
HUMAN: dict[str, dict[str, set[str]]] = {
    "off": {"begin": {"idle"}, "halt": {"halted"}},
    "idle": {"assign": {"working"}, "press": {INTERNAL}, "halt": {"halted"}, "end": {"off"}},
    "working": {"finish": {"idle"}, "withdraw": {"idle"}, "press": {INTERNAL},
                "halt": {"halted"}},
    "halted": {},
}

# The robot's task handshake (§7.1): a task runs (or is paused by a protective stop); an abort
# the cell asked for homes after it; a task past its timeout is aborted as overdue and ends as
# the robot's delegate (failed), where the cell decides (home or halt); an end reported after an
# abort was sent is still done; an emergency stop interrupts anything, and its clearing homes.
_EXECUTING = {"finished": {"idle"}, "failed": {"failed"}, "timeout": {"overdue"},
              "abort": {"aborting"}, "emergency_stop": {"estop"}, "halt": {"halted"}}
ROBOT: dict[str, dict[str, set[str]]] = {
    "off": {"begin": {"idle"}, "halt": {"halted"}},
    "idle": {"execute": {"executing"}, "home": {"homing"}, "emergency_stop": {"estop"},
             "halt": {"halted"}, "end": {"off"}},
    "executing": _EXECUTING,
    "executing_running": {**_EXECUTING, "protective_stop": {"executing_pstop"}},
    "executing_pstop": {**_EXECUTING, "cleared": {"executing_running"}},
    "aborting": {"aborted": {"homing"}, "finished": {"idle"}, "emergency_stop": {"estop"},
                 "halt": {"halted"}},
    "overdue": {"aborted": {"failed"}, "finished": {"idle"}, "emergency_stop": {"estop"},
                "halt": {"halted"}},
    "failed": {"home": {"homing"}, "emergency_stop": {"estop"}, "halt": {"halted"}},
    "homing": {"homed": {"idle"}, "emergency_stop": {"estop"}, "halt": {"halted"}},
    "estop": {"cleared": {"homing"}, "halt": {"halted"}},
    "halted": {},
}

# The cell's level loop (§3 Alg. 1, §11 "the chart shows the loop it runs"): a shift asks for a
# plan, runs its levels (a level boundary is a self-transition so the trail shows it), may be
# paused and resumed, ends the job (through the plan's rest when c is above the levels), folds
# job quality, and plans the next job or ends the shift; an infeasible plan or a scheduler fault
# puts the cell in fault. The scan steps Alg. 1 inside the state it is in.
_JOB = {"fail": {"fault"}}
CELL: dict[str, dict[str, set[str]]] = {
    "idle": {"begin": {"job_planning"}, "resumed": {"job_level"}, "scan": {INTERNAL},
             "fail": {"fault"}},
    "job": _JOB,
    "job_planning": {**_JOB, "planned": {"job_level", "fault"}, "scan": {INTERNAL}},
    "job_level": {**_JOB, "scan": {INTERNAL}, "level_started": {"job_level"},
                  "pause": {"job_paused"}, "job_done": {"job_rest", "job_end"}},
    "job_paused": {**_JOB, "scan": {INTERNAL}, "level_started": {"job_paused"},
                   "resume": {"job_level"}, "job_done": {"job_rest", "job_end"}},
    "job_rest": {**_JOB, "scan": {INTERNAL}, "rest_over": {"job_end"}},
    "job_end": {**_JOB, "evaluate": {"job_quality"}},
    "job_quality": {**_JOB, "next_job": {"job_planning", "ended"}},
    "ended": {"scan": {INTERNAL}},
    "fault": {"scan": {INTERNAL}},
}

# where one trigger from one state has two destinations, a guard chooses (and only there)
CHOICES = {"cell": {("planned", "job_planning"), ("job_done", "job_level"),
                    ("job_done", "job_paused"), ("next_job", "job_quality")},
           "human": set(), "robot": set()}

CHARTS = {"human": (HumanChart, HUMAN), "robot": (RobotChart, ROBOT),
          "cell": (lambda cell: CellChart(cell), CELL)}


def _chart(name: str, paper_cell: Any) -> Any:
    make = CHARTS[name][0]
    return make(paper_cell) if name == "cell" else make()


def _state_names(states: dict[str, Any], prefix: str = "") -> set[str]:
    out: set[str] = set()
    for name, st in states.items():
        out.add(prefix + name)
        out |= _state_names(st.states, f"{prefix}{name}_")
    return out


def _edges(machine: Any, trigger: str) -> set[tuple[str, str]]:
    """(source, destination) of every transition the machine holds for a trigger."""
    return {(t.source, t.dest if t.dest is not None else INTERNAL)
            for t in machine.get_transitions(trigger=trigger)}


def _declared_from(table: dict[str, dict[str, set[str]]], state: str) -> set[str]:
    """The table's triggers that are declared on this state itself (not only on a parent)."""
    parent = state.rpartition("_")[0] if "_" in state else None
    own = set(table[state])
    if parent in table:
        own -= {t for t in table[parent] if table[parent][t] == table[state].get(t)}
    return own


@pytest.mark.parametrize("name", list(CHARTS))
def test_the_machine_has_the_charts_states(name, paper_cell):
    machine = _chart(name, paper_cell).machine
    assert _state_names(machine.states) == set(CHARTS[name][1])
    assert set(machine.get_nested_state_names()) == set(CHARTS[name][1])


@pytest.mark.parametrize("name", list(CHARTS))
def test_each_state_takes_exactly_its_triggers(name, paper_cell):
    """`get_triggers(state)`: what the chart takes in each state (a parent's triggers count)."""
    machine = _chart(name, paper_cell).machine
    for state, row in CHARTS[name][1].items():
        assert set(machine.get_triggers(state)) == set(row), state


@pytest.mark.parametrize("name", list(CHARTS))
def test_each_triggers_transitions_are_the_tables(name, paper_cell):
    """Per trigger, the set source → destination, where a transition declared on a composite
    state (the cell's `job`, the robot's `executing`) counts once, from the composite."""
    machine = _chart(name, paper_cell).machine
    table = CHARTS[name][1]
    triggers = {t for row in table.values() for t in row}
    assert set(machine.events) == triggers
    for trigger in sorted(triggers):
        want = {(s, d) for s in table if trigger in _declared_from(table, s)
                for d in table[s][trigger]}
        assert _edges(machine, trigger) == want, trigger


@pytest.mark.parametrize("name", list(CHARTS))
def test_a_guard_chooses_only_between_two_destinations(name, paper_cell):
    """Two destinations from one state: one guard, true for one and false for the other; a
    single destination is never guarded (why the robot aborts is its state, not a flag)."""
    machine = _chart(name, paper_cell).machine
    for trigger in machine.events:
        by_source: dict[str, list[Any]] = {}
        for t in machine.get_transitions(trigger=trigger):
            by_source.setdefault(t.source, []).append(t)
        for source, ts in by_source.items():
            if (trigger, source) in CHOICES[name]:
                assert len(ts) == 2, (trigger, source)
                (a,), (b,) = (t.conditions for t in ts)
                assert a.func == b.func and a.target != b.target, (trigger, source)
            else:
                assert len(ts) == 1 and not ts[0].conditions, (trigger, source)


def test_the_cell_loop_is_a_cycle_through_the_job(paper_cell):
    """planning → level → end → quality → planning: a job leads to the next without leaving
    the job state, and the shift leaves it only to `ended` or `fault`."""
    machine = CellChart(paper_cell).machine
    step = {(t.source, t.dest) for e in machine.events
            for t in machine.get_transitions(trigger=e) if t.dest is not None}
    loop = ["job_planning", "job_level", "job_end", "job_quality", "job_planning"]
    assert all(pair in step for pair in zip(loop, loop[1:], strict=False))
    out_of_job = {d for s, d in step if s.startswith("job") and not d.startswith("job")}
    assert out_of_job == {"ended", "fault"}
