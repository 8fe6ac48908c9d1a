"""Load and validate a scenario (DESIGN §5): how the simulated world behaves.

The same scenario drives the in-process virtual-time simulation and the simulators over the
buses, so it lives in the core as a pure data contract, checked against the cell it is used with.
"""

from __future__ import annotations

import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from cellctl.core.cellfile_checker import Checker
from cellctl.core.errors import Problem, ScenarioError
from cellctl.core.levels import level_number
from cellctl.core.model import Agent, Cell

HUMAN_MESSAGES = ("delegate", "reassign")
ROBOT_MESSAGES = ("fail", "protective_stop", "safeguard_stop", "emergency_stop",
                  "automatic_mode_safeguard_stop", "three_position_stop", "reduced", "fault",
                  "violation")  # each safety event with `clears` (for reduced: when it ends)

TriggerKind = Literal["after_done", "on_start", "at"]
GivenLevels = tuple[tuple[str, ...], ...]

_TOP = {"seed", "human", "robot", "events", "description", "plans"}
_HUMAN = {"durations", "progress_noise"}
_ROBOT = {"durations"}
_EVENT = {"job", "when", "delay", "source", "message", "task", "clears", "fault"}


@dataclass(frozen=True)
class Trigger:
    kind: TriggerKind
    task: str | None = None  # after_done / on_start
    at: float | None = None  # seconds since the job's start


@dataclass(frozen=True)
class ScenarioEvent:
    job: str
    when: Trigger
    source: Agent
    message: str
    task: str | None = None
    delay: float = 0.0
    clears: float | None = None  # stops: seconds until cleared
    fault: int = 1  # robot fail: the FAULT code (1 grasp failed)


@dataclass(frozen=True)
class Scenario:
    seed: int = 0
    human_durations: Mapping[str, float] = field(default_factory=dict)
    robot_durations: Mapping[str, float] = field(default_factory=dict)
    progress_noise: float = 0.0
    events: tuple[ScenarioEvent, ...] = ()
    path: Path | None = None
    # optional, `cellctl sim` only: the schedule a job runs with instead of the MILP's (an
    # experiment reproduced with its own plan), as (S_H, S_R) levels
    plans: Mapping[str, tuple[GivenLevels, GivenLevels]] = field(default_factory=dict)

    def duration(self, cell: Cell, task: str, agent: Agent) -> float:
        """The real duration of `task` done by `agent`: the scenario's, else nominal."""
        table = self.human_durations if agent is Agent.HUMAN else self.robot_durations
        if task in table:
            return table[task]
        return cell.tasks[task].time(agent)

    def events_for(self, job: str, source: Agent | None = None) -> list[ScenarioEvent]:
        return [e for e in self.events if e.job == job and (source is None or e.source is source)]


NOMINAL = Scenario()


def load_scenario(path: str | Path, cell: Cell) -> Scenario:
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except OSError as e:
        raise ScenarioError(p, [Problem("(file)", f"cannot read: {e.strerror or e}")]) from None
    except UnicodeDecodeError as e:
        raise ScenarioError(p, [Problem("(file)", f"not UTF-8 text: byte {e.start}")]) from None
    except tomllib.TOMLDecodeError as e:
        raise ScenarioError(p, [Problem("(syntax)", f"not valid TOML: {e}")]) from None
    return parse_scenario(data, cell, p)


def parse_scenario(data: Mapping[str, Any], cell: Cell, path: str | Path = "<scenario>"
                   ) -> Scenario:
    ck = Checker()
    ck.keys(data, _TOP, "")
    seed = data.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int):
        ck.bad("seed", f"must be an integer, got {seed!r}")
        seed = 0
    human = ck.table(data.get("human", {}), "human")
    ck.keys(human, _HUMAN, "human")
    robot = ck.table(data.get("robot", {}), "robot")
    ck.keys(robot, _ROBOT, "robot")
    hd = _durations(ck, human, "human", cell)
    rd = _durations(ck, robot, "robot", cell)
    noise = ck.number(human, "progress_noise", "human", default=0.0, nonnegative=True) or 0.0
    events = []
    raw = data.get("events", [])
    if not isinstance(raw, list):
        ck.bad("events", "must be an array of tables ([[events]])")
        raw = []
    for i, e in enumerate(raw):
        ev = _event(ck, ck.table(e, f"events[{i}]"), f"events[{i}]", cell)
        if ev is not None:
            events.append(ev)
    plans = _plans(ck, data.get("plans", {}), cell)
    if ck.problems:
        raise ScenarioError(path, ck.problems)
    return Scenario(seed=seed, human_durations=hd, robot_durations=rd, progress_noise=noise,
                    events=tuple(events), plans=plans,
                    path=Path(path) if str(path) != "<scenario>" else None)


def _durations(ck: Checker, side: Mapping[str, Any], name: str, cell: Cell) -> dict[str, float]:
    t = ck.table(side.get("durations", {}), f"{name}.durations")
    out = {}
    for task in t:
        if task not in cell.tasks:
            ck.bad(f"{name}.durations.{task}", "names an unknown task")
            continue
        if not cell.tasks[task].able(Agent(name)):
            ck.bad(f"{name}.durations.{task}",
                   f"the {name} is not able to do {task} (a duration for it is never used)")
            continue
        v = ck.number(t, task, f"{name}.durations", positive=True)
        if v is not None:
            out[task] = v
    return out


def _event(ck: Checker, e: Mapping[str, Any], where: str, cell: Cell) -> ScenarioEvent | None:
    n = len(ck.problems)
    ck.keys(e, _EVENT, where)
    job = ck.string(e, "job", where, None)
    if "job" not in e:
        ck.bad(f"{where}.job", "missing")
    elif job is not None and job not in cell.jobs:
        ck.bad(f"{where}.job", f"names an unknown job {job!r}")
    elif job is not None and job not in cell.shift:
        ck.bad(f"{where}.job", f"job {job!r} is not in the shift ({', '.join(cell.shift)}): "
               "the event would never fire")
    src = ck.string(e, "source", where, None, ("human", "robot"))
    if "source" not in e:
        ck.bad(f"{where}.source", "missing (human | robot)")
    allowed = HUMAN_MESSAGES if src == "human" else ROBOT_MESSAGES
    msg = ck.string(e, "message", where, None, allowed if src else None)
    if "message" not in e:
        ck.bad(f"{where}.message", "missing")
    task = ck.string(e, "task", where, None)
    if task is not None and task not in cell.tasks:
        ck.bad(f"{where}.task", f"names an unknown task {task!r}")
    delay = ck.number(e, "delay", where, default=0.0, nonnegative=True) or 0.0
    clears = ck.number(e, "clears", where, default=None, positive=True)
    fault = e.get("fault", 1)
    if isinstance(fault, bool) or not isinstance(fault, int) or not 0 < fault <= 65535:
        ck.bad(f"{where}.fault", f"must be an integer 1..65535, got {fault!r}")
    trigger = _trigger(ck, e.get("when"), f"{where}.when", cell)
    if trigger is not None and trigger.task is not None and job in cell.jobs \
            and trigger.task not in cell.jobs[job].tasks:
        ck.bad(f"{where}.when.{trigger.kind}",
               f"{trigger.task} is not a task of job {job}: the trigger would never fire")
    if len(ck.problems) > n or trigger is None or job is None or src is None or msg is None:
        return None
    return ScenarioEvent(job=job, when=trigger, source=Agent(src), message=msg, task=task,
                         delay=delay, clears=clears, fault=fault)


def _trigger(ck: Checker, w: Any, where: str, cell: Cell) -> Trigger | None:
    if w is None:
        ck.bad(where, "missing: { after_done = TASK } | { on_start = TASK } | { at = SECONDS }")
        return None
    w = ck.table(w, where)
    if len(w) != 1 or next(iter(w)) not in ("after_done", "on_start", "at"):
        ck.bad(where, "must be exactly one of { after_done = TASK }, { on_start = TASK }, "
               "{ at = SECONDS }")
        return None
    kind = next(iter(w))
    if kind == "at":
        at = ck.number(w, "at", where, nonnegative=True)
        return None if at is None else Trigger("at", at=at)
    task = ck.string(w, kind, where, None)
    if task is None:
        return None
    if task not in cell.tasks:
        ck.bad(f"{where}.{kind}", f"names an unknown task {task!r}")
        return None
    return Trigger(kind, task=task)  # type: ignore[arg-type]


def _plans(ck: Checker, raw: Any, cell: Cell) -> dict[str, tuple[GivenLevels, GivenLevels]]:
    """`[plans.JOB]` with `human` and `robot` as arrays of levels, each an array of tasks."""
    out = {}
    for job, spec in ck.table(raw, "plans").items():
        where = f"plans.{job}"
        if job not in cell.jobs:
            ck.bad(where, f"names an unknown job {job!r}")
            continue
        spec = ck.table(spec, where)
        ck.keys(spec, {"human", "robot"}, where)
        n = len(ck.problems)
        sides = {a: _levels(ck, spec, a, where) for a in (Agent.HUMAN, Agent.ROBOT)}
        if len(ck.problems) == n:
            _check_plan(ck, cell, job, sides, where)
        if len(ck.problems) == n:
            out[job] = (sides[Agent.HUMAN], sides[Agent.ROBOT])
    return out


def _levels(ck: Checker, spec: Mapping[str, Any], agent: Agent, where: str) -> GivenLevels:
    key = f"{where}.{agent.value}"
    raw = spec.get(agent.value)
    if raw is None:
        ck.bad(key, "missing: an array of levels, e.g. [[\"T3\", \"T4\"], [\"T1\"]]")
        return ()
    ok = isinstance(raw, list) and all(
        isinstance(lv, list) and all(isinstance(t, str) for t in lv) for lv in raw)
    if not ok:
        ck.bad(key, "must be an array of levels, each an array of task names")
        return ()
    return tuple(tuple(lv) for lv in raw)


def _check_plan(ck: Checker, cell: Cell, job: str, sides: Mapping[Agent, GivenLevels],
                where: str) -> None:
    """Every task of the job once, by an able agent, after its predecessors' levels."""
    names = cell.jobs[job].tasks
    level: dict[str, int] = {}
    for agent, levels in sides.items():
        for li, lv in enumerate(levels):
            key = f"{where}.{agent.value}[{li}]"
            for t in lv:
                if t not in names:
                    ck.bad(key, f"{t} is not a task of job {job}")
                elif t in level:
                    ck.bad(key, f"{t} is placed twice")
                elif not cell.tasks[t].able(agent):
                    ck.bad(key, f"the {agent.value} is not able to do {t}")
                else:
                    level[t] = li
    missing = [t for t in names if t not in level]
    if missing:
        ck.bad(where, f"does not place {', '.join(missing)}")
    preds = cell.predecessors(job)
    for t, li in level.items():
        for p in preds[t]:
            if p in level and level[p] >= li:
                ck.bad(where, f"{t} (level {level_number(li)}) must be in a later level than its "
                       f"predecessor {p} (level {level_number(level[p])})")
