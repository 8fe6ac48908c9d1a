"""Where a journaled shift stands, for `cellctl run` after a crash, a kill or a power loss.

Folds the shift's records (record.py's fold, so the report and the resume agree) and finds
the job under way: its plan, its start, the job quality it was planned from, the human's work
so far, the scheduler's execution as last committed (the tasks in hand go back to the front
of their level: the human is asked to confirm theirs on the panel, the robot's is adopted when
the robot has it already), and the robot command last given with the CMD_SEQ it was written
with — so a command the robot has taken is never sent again.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from cellctl.core.jobquality import HumanWork
from cellctl.core.model import Agent, Cell, JobQualityState, Plan
from cellctl.core.scheduler.execution import Execution
from cellctl.core.scheduler.schedule import Schedule
from cellctl.runtime.service.record import Recorder, state_from_json

Record = dict[str, Any]


def execution_to_json(ex: Execution) -> dict[str, Any]:
    return {"human": [list(x) for x in ex.schedule.human],
            "robot": [list(x) for x in ex.schedule.robot], "level": ex.level,
            "in_hand": {"human": ex.human, "robot": ex.robot},
            "finished": sorted(ex.finished), "pulled": list(ex.pulled)}


def execution_from_json(d: dict[str, Any]) -> Execution:
    """The execution with the tasks in hand put back at the front of their level."""
    human = [list(x) for x in d["human"]]
    robot = [list(x) for x in d["robot"]]
    lv = d["level"]
    for agent, levels in (("human", human), ("robot", robot)):
        task = d["in_hand"].get(agent)
        if task and task not in d["finished"] and lv < len(levels):
            levels[lv].insert(0, task)
    return Execution(schedule=Schedule(tuple(map(tuple, human)), tuple(map(tuple, robot))),
                     level=lv, finished=frozenset(d["finished"]))


@dataclass
class RobotIntent:
    """The last robot command of the job under way whose end the journal does not know."""

    code: str  # execute | home | abort
    task: str | None
    seq: int | None  # CMD_SEQ chosen with it (or, if the driver had to, the one written)
    previous_seq: int | None  # the CMD_SEQ written before it
    program: int | None = None  # CMD_PROGRAM it carries


@dataclass
class Resume:
    position: int  # the job's position in the shift, from 0
    state: JobQualityState  # the job quality the job is (or was) planned from
    last_t: float  # the cell time of the last record
    last_wall: float
    plan: Plan | None = None  # None: plan this job (not started)
    t0: float = 0.0
    execution: Execution | None = None
    started: dict[str, float] = field(default_factory=dict)
    work: list[HumanWork] = field(default_factory=list)
    robot: RobotIntent | None = None
    in_hand: dict[str, str | None] = field(default_factory=dict)
    boot_id: str | None = None  # the boot the journal's last start ran on
    last_boot: float | None = None  # CLOCK_BOOTTIME of the last record
    last_seq: int | None = None  # the CMD_SEQ last chosen or written


def resume_point(cell: Cell, records: list[Record]) -> Resume | None:
    """None when there is nothing to resume (no shift, or it ended or faulted)."""
    if not records:
        return None
    rec = Recorder(cell)
    for r in records:
        rec.apply(r)
    if rec.ended or rec.fault is not None:
        return None
    last_wall = max(r.get("wall", 0.0) for r in records)
    n_ended = sum(r["kind"] == "job_ended" for r in records)
    state = rec.state
    start_i = max((i for i, r in enumerate(records) if r["kind"] == "job_started"),
                  default=None)
    asked = [r for r in records if r["kind"] == "plan_asked"]
    if asked:
        state = state_from_json(asked[-1]["state"])
    clocks = _clocks(records)
    if start_i is None or records[start_i]["position"] <= n_ended:
        return Resume(position=n_ended, state=state, last_t=rec.last_t, last_wall=last_wall,
                      **clocks)
    js = records[start_i]
    # a resume starts the job again (a job_started of the same position): the job's robot
    # commands are looked for from its first start, so a second restart still knows them
    first_i = next(i for i, r in enumerate(records) if r["kind"] == "job_started"
                   and r["position"] == js["position"])
    tail = records[start_i:]
    snaps = [r for r in tail if r["kind"] == "execution"]
    plan = Plan.from_json(js["plan"])
    if snaps:
        ex = execution_from_json(snaps[-1]["execution"])
        in_hand = snaps[-1]["execution"]["in_hand"]
    else:
        ex = Execution(schedule=Schedule(tuple(lv.human for lv in plan.levels),
                                         tuple(lv.robot for lv in plan.levels)))
        in_hand = {}
    job = rec.current or {}
    t0 = js["t"]
    work, started = [], {}
    for e in job.get("timeline", []):
        if e["agent"] == Agent.HUMAN.value and e["outcome"] == "done":
            work.append(HumanWork(e["task"], e["end"] - e["start"]))
        elif e["agent"] == Agent.HUMAN.value and e["end"] is None:
            started[e["task"]] = t0 + e["start"]
    return Resume(position=js["position"] - 1, state=state, last_t=rec.last_t,
                  last_wall=last_wall, plan=plan, t0=t0, execution=ex, started=started,
                  work=work, robot=_robot_intent(records, first_i), in_hand=in_hand,
                  **clocks)


def _clocks(records: list[Record]) -> dict[str, Any]:
    """The boot the last start ran on, the boot clock of the last record, the last seq."""
    starts = [r for r in records if r["kind"] in ("shift_started", "resumed")]
    boots = [r["boot"] for r in records if isinstance(r.get("boot"), int | float)]
    seqs = [r["seq"] for r in records if r["kind"] in ("robot_command", "robot_written")
            and isinstance(r.get("seq"), int)]
    return {"boot_id": starts[-1].get("boot_id") if starts else None,
            "last_boot": max(boots) if boots else None,
            "last_seq": seqs[-1] if seqs else None}


_CODES = {"execute": 1, "abort": 2, "home": 3}  # CMD_CODE (DESIGN §7.1)


def _robot_intent(records: list[Record], start: int) -> RobotIntent | None:
    """The job's last robot command not known finished, with the CMD_SEQ journaled with it
    (a `robot_written` of the same code and program says which one the driver wrote)."""
    last: RobotIntent | None = None
    seq_before: int | None = None
    for i, r in enumerate(records):
        if r["kind"] == "robot_command" and i > start:
            prev = last.seq if last is not None and last.seq is not None else seq_before
            last = RobotIntent(r["code"], r.get("task"), r.get("seq"), prev, r.get("program"))
        elif r["kind"] == "robot_written":
            seq_before = r["seq"]
            if last is not None and _CODES.get(last.code) == r.get("code") and (
                    last.program is None or last.program == r.get("program")):
                last.seq = r["seq"]
        elif r["kind"] == "robot_finished" and last is not None and last.seq == r["seq"]:
            last = None
    return last


def shift_jobs(cell: Cell, records: list[Record]) -> tuple[str, ...]:
    """The jobs of the journaled shift: those it started with (the cell file's, or the
    plant's StartShift) and every job the plant queued since — nothing queued is lost."""
    jobs: list[str] = list(cell.shift)
    for r in records:
        if r["kind"] == "shift_started" and r.get("jobs") is not None:
            jobs = list(r["jobs"])
        elif r["kind"] == "opcua_call" and r.get("accepted") and r["method"] == "EnqueueJobs":
            jobs = list(r["jobs"])
    return tuple(jobs)


def plant_hold(records: list[Record]) -> str | None:
    """The plant's Hold still standing at the end of the journal (None: none)."""
    held: str | None = None
    for r in records:
        if r["kind"] == "opcua_call" and r.get("accepted"):
            if r["method"] == "Hold":
                held = str(r["arguments"][0]) if r["arguments"] else "held by the plant"
            elif r["method"] == "Release":
                held = None
    return held
