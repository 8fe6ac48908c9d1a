"""Load and validate a cell file (TOML, DESIGN §4).

Every problem is reported with the file and the key path (``tasks.T5.human.time``) so that an
integrator can fix the file without reading code; all problems are collected, and nothing is
returned from an invalid file.
"""

from __future__ import annotations

import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from cellctl.core.cellfile_checker import Checker, show
from cellctl.core.cellfile_hardware import SCREEN_KEYS, check_hardware, check_opcua
from cellctl.core.errors import CellFileError, Problem
from cellctl.core.graph import find_cycle
from cellctl.core.model import (
    RESCHEDULE_POLICIES,
    REST_MODES,
    AssignmentConfig,
    Capability,
    Cell,
    Job,
    Metric,
    MonitoringConfig,
    SchedulerConfig,
    Task,
)
from cellctl.core.monitoring.remaining import METHODS as REMAINING_METHODS

SOLVERS = ("cbc", "highs", "gurobi")
# the ranges of DESIGN §12 (README's key table shows each)
SCAN_PERIOD_MS = (1.0, 1000.0)
TASK_TIME_MAX_S = 86_400.0
TIME_LIMIT_S = (0.01, 3600.0)
MAX_TASKS = 10_000
MAX_SHIFT_JOBS = 100_000
FORMULATIONS = ("strong", "plain")

_TOP_KEYS = {
    "cell", "assignment", "metrics", "tasks", "jobs", "shift",
    "robot", "panel", "monitoring", "journal", "scheduler", "screen", "opcua",
}
_CELL_KEYS = {"name", "scan_period_ms", "description"}
_ASSIGNMENT_KEYS = {"solver", "time_limit_s", "formulation"}
_METRIC_KEYS = {"name", "kind", "bound", "window_s"}
_TASK_KEYS = {"description", "robot", "human", "loads", "after", "number"}
_ROBOT_CAP_KEYS = {"cost", "time", "program", "able"}
_HUMAN_CAP_KEYS = {"cost", "time", "able"}
_JOB_KEYS = {"tasks", "description"}
_SHIFT_KEYS = {"jobs"}
_ROBOT_KEYS = {
    "host", "modbus_port", "dashboard_port", "home_program", "home_time", "unit_id",
    "timeout_factor", "timeout_margin_s", "on_stop", "program",
    "autoplay", "auto_unlock", "auto_power_on", "pc_watchdog_ms", "dashboard_timeout_s",
}
_MONITORING_KEYS = {"method", "remaining", "stream", "references"}
_JOURNAL_KEYS = {"path", "min_free_mb", "keep_shifts", "commit_timeout_ms"}
_OPCUA_KEYS = {"endpoint", "users_file", "anonymous", "pki"}
_SCHEDULER_KEYS = {"reschedule", "lookahead", "rest"}


def _declared(raw: Any, key: str) -> set[str]:
    """The string values of `key` in a raw array of tables, whatever else is wrong with it."""
    if not isinstance(raw, list):
        return set()
    return {t[key] for t in raw if isinstance(t, Mapping) and isinstance(t.get(key), str)}


def load_cell(path: str | Path) -> Cell:
    """Read and validate a cell file; raise CellFileError naming every problem."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as e:
        raise CellFileError(p, [Problem("(file)", f"cannot read: {e.strerror or e}")]) from None
    except UnicodeDecodeError as e:
        raise CellFileError(p, [Problem("(file)", f"not UTF-8 text: byte {e.start}")]) from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise CellFileError(p, [Problem("(syntax)", f"not valid TOML: {e}")]) from None
    return parse_cell(data, p)


def parse_cell(data: Mapping[str, Any], path: str | Path = "<cell>") -> Cell:
    """Validate an already-parsed cell document."""
    ck = Checker()
    ck.keys(data, _TOP_KEYS, "")

    cell_t = ck.table(data.get("cell", {}), "cell")
    ck.keys(cell_t, _CELL_KEYS, "cell")
    default_name = Path(path).stem if str(path) != "<cell>" else "cell"
    name = ck.string(cell_t, "name", "cell", default_name) or default_name
    scan = ck.number(cell_t, "scan_period_ms", "cell", default=10.0, positive=True,
                     lo=SCAN_PERIOD_MS[0],
                     hi=SCAN_PERIOD_MS[1]) or 10.0

    asg_t = ck.table(data.get("assignment", {}), "assignment")
    ck.keys(asg_t, _ASSIGNMENT_KEYS, "assignment")
    assignment = AssignmentConfig(
        solver=ck.string(asg_t, "solver", "assignment", "cbc", SOLVERS) or "cbc",
        time_limit_s=ck.number(asg_t, "time_limit_s", "assignment", default=5.0, positive=True,
                               lo=TIME_LIMIT_S[0], hi=TIME_LIMIT_S[1]) or 5.0,
        formulation=ck.string(asg_t, "formulation", "assignment", "strong", FORMULATIONS)
        or "strong",
    )

    metrics = _metrics(ck, data.get("metrics", []))
    # names declared in [[metrics]], valid or not: a broken declaration is reported once,
    # not again at every task that loads it
    metric_names = {m.name for m in metrics} | _declared(data.get("metrics"), "name")
    tasks = _tasks(ck, data.get("tasks"), metric_names)
    jobs = _jobs(ck, data.get("jobs"), tasks)
    raw_jobs = data.get("jobs")
    shift = _shift(ck, data.get("shift"), jobs,
                   set(raw_jobs) if isinstance(raw_jobs, Mapping) else set(),
                   may_wait="opcua" in data)

    mon_t = ck.table(data.get("monitoring", {}), "monitoring")
    ck.keys(mon_t, _MONITORING_KEYS, "monitoring")
    refs = ck.string(mon_t, "references", "monitoring", None)
    base = Path(path).parent if str(path) != "<cell>" else Path(".")
    monitoring = MonitoringConfig(
        method=ck.string(mon_t, "method", "monitoring", "elapsed", ("oedtw", "elapsed"))
        or "elapsed",
        remaining=ck.string(mon_t, "remaining", "monitoring", MonitoringConfig().remaining,
                            REMAINING_METHODS)
        or MonitoringConfig().remaining,
        stream=ck.string(mon_t, "stream", "monitoring", None),
        references=(base / refs) if refs else None,
    )

    scheduler = _scheduler(ck, data.get("scheduler", {}))
    robot = _section(ck, data, "robot", _ROBOT_KEYS)
    panel = _section(ck, data, "panel", None)
    journal = _section(ck, data, "journal", _JOURNAL_KEYS)
    screen = _section(ck, data, "screen", SCREEN_KEYS)
    check_hardware(ck, robot, panel, journal, monitoring.stream, screen, base)
    opcua = _section(ck, data, "opcua", _OPCUA_KEYS)
    if opcua is not None:
        check_opcua(ck, opcua)

    if ck.problems:
        raise CellFileError(path, ck.problems)
    return Cell(
        name=name, tasks=tasks, jobs=jobs, shift=shift, metrics=tuple(metrics),
        scan_period_ms=scan, assignment=assignment, monitoring=monitoring,
        scheduler=scheduler, robot=robot, panel=panel, journal=journal, screen=screen,
        opcua=opcua,
        path=Path(path) if str(path) != "<cell>" else None,
    )


def _scheduler(ck: Checker, raw: Any) -> SchedulerConfig:
    """`[scheduler]`: the rescheduling policy and the human's look-ahead (DESIGN §3.4)."""
    t = ck.table(raw, "scheduler")
    ck.keys(t, _SCHEDULER_KEYS, "scheduler")
    default = SchedulerConfig()
    policy = (ck.string(t, "reschedule", "scheduler", default.reschedule, RESCHEDULE_POLICIES)
              or default.reschedule)
    look = t.get("lookahead", default.lookahead)
    if not isinstance(look, bool):
        ck.bad("scheduler.lookahead", f"must be true or false, got {show(look)}")
        look = default.lookahead
    rest = ck.string(t, "rest", "scheduler", default.rest, REST_MODES) or default.rest
    return SchedulerConfig(reschedule=policy, lookahead=look, rest=rest)


def _section(ck: Checker, data: Mapping[str, Any], name: str,
             allowed: set[str] | None) -> Mapping[str, Any] | None:
    if name not in data:
        return None
    t = ck.table(data[name], name)
    if allowed is not None:
        ck.keys(t, allowed, name)
    return dict(t)


def _metrics(ck: Checker, raw: Any) -> list[Metric]:
    if not isinstance(raw, list):
        ck.bad("metrics", "must be an array of tables ([[metrics]])")
        return []
    out: list[Metric] = []
    seen: set[str] = set()
    for i, m in enumerate(raw):
        where = f"metrics[{i}]"
        m = ck.table(m, where)
        ck.keys(m, _METRIC_KEYS, where)
        name = ck.string(m, "name", where, None)
        if name is None:
            if "name" not in m:
                ck.bad(f"{where}.name", "missing")
            continue
        where = f"metrics[{i}] ({name})"
        if name in seen:
            ck.bad(f"metrics[{i}].name", f"duplicate metric name {name!r}")
        seen.add(name)
        kind = ck.string(m, "kind", f"metrics[{i}]", None, ("average", "summed"))
        if "kind" not in m:
            ck.bad(f"metrics[{i}].kind", "missing (average | summed)")
        bound = ck.number(m, "bound", f"metrics[{i}]", required=True, positive=True)
        window = ck.number(m, "window_s", f"metrics[{i}]", default=None, positive=True)
        if kind is not None and bound is not None:
            out.append(Metric(name=name, kind=kind, bound=bound, window_s=window))  # type: ignore[arg-type]
    return out


def _capability(ck: Checker, t: Mapping[str, Any], side: str, where: str) -> Capability:
    key = f"{where}.{side}"
    if side not in t:
        return Capability(able=False)
    c = ck.table(t[side], key)
    ck.keys(c, _ROBOT_CAP_KEYS if side == "robot" else _HUMAN_CAP_KEYS, key)
    able = c.get("able", True)
    if not isinstance(able, bool):
        ck.bad(f"{key}.able", f"must be true or false, got {show(able)}")
        return Capability(able=False)
    if not able and "time" in c:
        ck.bad(f"{key}.time", "contradicts able = false (drop one of them)")
    cost = ck.number(c, "cost", key, default=0.0, nonnegative=True) or 0.0
    program = None
    if "program" in c:
        program = ck.program_number(c, "program", key)
    if not able:
        return Capability(able=False, cost=cost, program=program)
    time = ck.number(c, "time", key, required=True, positive=True)
    if time is not None and time > TASK_TIME_MAX_S:
        ck.bad(f"{key}.time", f"must be 0 < t <= {TASK_TIME_MAX_S:g} s, got {time:g}")
        time = None
    if time is None:
        return Capability(able=False, cost=cost, program=program)
    return Capability(able=True, time=time, cost=cost, program=program)


def _tasks(ck: Checker, raw: Any, metric_names: set[str]) -> dict[str, Task]:
    if raw is None:
        ck.bad("tasks", "missing: the cell needs at least one [tasks.NAME] table")
        return {}
    raw = ck.table(raw, "tasks")
    if len(raw) > MAX_TASKS:
        ck.bad("tasks", f"at most {MAX_TASKS} tasks a cell, got {len(raw)}")
        return {}
    tasks: dict[str, Task] = {}
    numbers: dict[int, str] = {}
    for pos, (name, t) in enumerate(raw.items(), start=1):
        where = f"tasks.{name}"
        before = len(ck.problems)
        t = ck.table(t, where)
        ck.keys(t, _TASK_KEYS, where)
        human = _capability(ck, t, "human", where)
        robot = _capability(ck, t, "robot", where)
        if not human.able and not robot.able and len(ck.problems) == before:
            ck.bad(where, "no agent is able to do it (give human.time or robot.time)")
        loads: dict[str, float] = {}
        if "loads" in t:
            lt = ck.table(t["loads"], f"{where}.loads")
            for mname in lt:
                if mname not in metric_names:
                    ck.bad(f"{where}.loads.{mname}", "names a metric that is not declared in "
                           "[[metrics]]")
                    continue
                v = ck.number(lt, mname, f"{where}.loads", nonnegative=True)
                if v is not None:
                    loads[mname] = v
        after = ck.names(t, "after", where)
        number = pos
        if "number" in t:
            number = ck.program_number(t, "number", where) or pos
        if number in numbers:
            ck.bad(f"{where}.number", f"task number {number} is also used by "
                   f"tasks.{numbers[number]}")
        numbers[number] = name
        desc = t.get("description", "")
        if not isinstance(desc, str):
            ck.bad(f"{where}.description", f"must be a string, got {show(desc)}")
            desc = ""
        tasks[name] = Task(name=name, number=number, description=desc, human=human,
                           robot=robot, loads=loads, after=tuple(after))
    for name, task in tasks.items():
        for p in task.after:
            if p not in tasks:
                ck.bad(f"tasks.{name}.after", f"names an unknown task {p!r}")
            elif p == name:
                ck.bad(f"tasks.{name}.after", "a task cannot come after itself")
    graph = {n: [p for p in t.after if p in tasks and p != n] for n, t in tasks.items()}
    cycle = find_cycle(graph)
    if cycle:
        ck.bad(f"tasks.{cycle[0]}.after", "precedence cycle: " + " -> ".join(
            reversed(cycle + [cycle[0]])))
    return tasks


def _jobs(ck: Checker, raw: Any, tasks: Mapping[str, Task]) -> dict[str, Job]:
    if raw is None:
        ck.bad("jobs", "missing: the cell needs at least one [jobs.NAME] table")
        return {}
    raw = ck.table(raw, "jobs")
    jobs: dict[str, Job] = {}
    for name, j in raw.items():
        where = f"jobs.{name}"
        j = ck.table(j, where)
        ck.keys(j, _JOB_KEYS, where)
        if "tasks" not in j:
            ck.bad(f"{where}.tasks", "missing")
            continue
        names = ck.names(j, "tasks", where)
        if not names and isinstance(j.get("tasks"), list):
            ck.bad(f"{where}.tasks", "a job needs at least one task")
        seen: set[str] = set()
        for n in names:
            if n not in tasks:
                ck.bad(f"{where}.tasks", f"names an unknown task {n!r}")
            if n in seen:
                ck.bad(f"{where}.tasks", f"names task {n!r} twice")
            seen.add(n)
        jobs[name] = Job(name=name, tasks=tuple(names))
    return jobs


def _shift(ck: Checker, raw: Any, jobs: Mapping[str, Job], declared: set[str], *,
           may_wait: bool = False) -> tuple[str, ...]:
    """The shift's jobs; empty only with [opcua] (`run` waits for StartShift, §12)."""
    if raw is None:
        return tuple(jobs)
    raw = ck.table(raw, "shift")
    ck.keys(raw, _SHIFT_KEYS, "shift")
    names = ck.names(raw, "jobs", "shift")
    if len(names) > MAX_SHIFT_JOBS:
        ck.bad("shift.jobs", f"at most {MAX_SHIFT_JOBS} jobs a shift, got {len(names)}")
        return ()
    if "jobs" in raw and not names and isinstance(raw["jobs"], list) and not may_wait:
        ck.bad("shift.jobs", "is empty: a shift needs at least one job")
    for n in names:
        if n not in jobs and n not in declared:  # a broken job is reported where it is
            ck.bad("shift.jobs", f"names an unknown job {n!r}")
    return tuple(names)
