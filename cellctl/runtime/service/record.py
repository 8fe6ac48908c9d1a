"""The shift as it happened, in the JSON shape of DESIGN §6 (`sim --json`, `report --json`).

The charts' trail (task started/ended, replies, job start/end, faults) is first turned into
plain records (`to_record`: JSON-able dicts with the cell time `t`) and then folded (`apply`);
the journal stores the same records, so `cellctl report` and a resumed `cellctl run` rebuild the
shift by folding them again — one fold for live runs, reports and resumes. Times in the result
are cell seconds from each job's start. A job's metrics are each metric's value over the shift so
far at the job's end, from real durations (what the next plan starts from); a job that ends in
fault has them from the work done up to the fault (the cell chart folds it in).
"""

from __future__ import annotations

from typing import Any

from cellctl.core.levels import level_number
from cellctl.core.model import Agent, Cell, JobQualityState, MetricState
from cellctl.runtime.ports.plant import PlantCall
from statecharts.commands import (
    Answered,
    CellFault,
    Held,
    JobEnded,
    JobStarted,
    PlanJob,
    Released,
    RescheduledAt,
    Rest,
    RobotCommand,
    ShiftEnded,
    TaskEnded,
    TaskStarted,
)

_NDIGITS = 6
Record = dict[str, Any]


def _r(t: float) -> float:
    return round(t, _NDIGITS)


def state_to_json(state: JobQualityState) -> dict[str, list[float]]:
    """Each metric as [K0, t_e, t_m], then for a windowed metric its recent jobs' c, load."""
    return {n: [s.k0, s.t_e, s.t_m, *(x for job in state.recent.get(n, ()) for x in job)]
            for n, s in state.metrics.items()}


def state_from_json(d: dict[str, list[float]]) -> JobQualityState:
    metrics = {n: MetricState(*map(float, v[:3])) for n, v in d.items()}
    recent = {n: tuple((float(v[k]), float(v[k + 1])) for k in range(3, len(v) - 1, 2))
              for n, v in d.items() if len(v) > 3}
    return JobQualityState(metrics, recent)


def to_record(cmd: Any, level: int | None) -> Record | None:
    """A trail item as a journal record (None: not part of the record of the shift)."""
    lv = level_number(level)
    if isinstance(cmd, JobStarted):
        return {"kind": "job_started", "t": cmd.time, "job": cmd.job,
                "position": cmd.position, "plan": cmd.plan.to_json()}
    if isinstance(cmd, TaskStarted):
        return {"kind": "task_started", "t": cmd.time, "agent": cmd.agent.value,
                "task": cmd.task, "level": lv}
    if isinstance(cmd, TaskEnded):
        return {"kind": "task_ended", "t": cmd.time, "agent": cmd.agent.value,
                "task": cmd.task, "outcome": cmd.outcome, "level": lv}
    if isinstance(cmd, Answered):
        a, m = cmd.answer, cmd.answer.message
        rec = {"kind": "reply", "t": cmd.time, "msg_time": m.time, "source": m.source.value,
               "message": m.kind, "task": a.task, "accepted": bool(a.accepted),
               "reason": a.reason, "code": int(a.code), "level": lv}
        if getattr(m, "via", ""):
            rec["via"] = m.via
        return rec
    if isinstance(cmd, JobEnded):
        return {"kind": "job_ended", "t": cmd.time, "job": cmd.job,
                "metrics": dict(cmd.metrics), "state": state_to_json(cmd.state)}
    if isinstance(cmd, CellFault):
        return {"kind": "fault", "t": cmd.time, "reason": cmd.reason, "task": cmd.task,
                "metrics": None if cmd.metrics is None else dict(cmd.metrics),
                "state": None if cmd.state is None else state_to_json(cmd.state)}
    if isinstance(cmd, ShiftEnded):
        return {"kind": "shift_ended", "t": cmd.time, "state": state_to_json(cmd.state)}
    if isinstance(cmd, PlanJob):
        return {"kind": "plan_asked", "job": cmd.job, "position": cmd.position,
                "state": state_to_json(cmd.state)}
    if isinstance(cmd, RescheduledAt):
        m = cmd.moved
        return {"kind": "rescheduled", "t": cmd.time, "tasks": list(m.tasks),
                "level": level_number(m.level), "t_res": m.t_res, "window": m.window,
                "returned": list(m.returned)}
    if isinstance(cmd, RobotCommand):
        return {"kind": "robot_command", "code": cmd.code, "task": cmd.task, "level": lv}
    if isinstance(cmd, Held):
        return {"kind": "hold", "t": cmd.time, "why": cmd.why, "reason": cmd.reason,
                "level": lv}
    if isinstance(cmd, Released):
        return {"kind": "release", "t": cmd.time, "why": cmd.why, "level": lv}
    if isinstance(cmd, Rest):
        return {"kind": "rest", "t": cmd.time, "until": cmd.until, "level": lv,
                "reason": cmd.reason}
    if isinstance(cmd, PlantCall):
        return {"kind": "opcua_call", "t": cmd.time, "user": cmd.user, "method": cmd.method,
                "arguments": list(cmd.arguments), "status": cmd.status,
                "accepted": cmd.accepted, "reason": cmd.reason, "jobs": list(cmd.jobs),
                "level": lv}
    return None


class Recorder:
    def __init__(self, cell: Cell) -> None:
        self.cell = cell
        self.jobs: list[dict[str, Any]] = []
        self._t0 = 0.0
        self._open: dict[str, dict[str, Any]] = {}  # agent -> its open timeline entry
        self.fault: str | None = None
        self.state = JobQualityState()
        self.ended = False
        self.last_t = 0.0
        self.emergencies: list[dict[str, Any]] = []
        self.downtime: list[dict[str, Any]] = []
        self.dashboard: list[dict[str, Any]] = []
        self._down_ended: dict[str, dict[str, Any]] = {}  # agent -> entry closed at a resume
        self._plant: list[dict[str, Any]] = []  # plant calls before the shift's first job

    @property
    def current(self) -> dict[str, Any] | None:
        return self.jobs[-1] if self.jobs else None

    def observe(self, cmd: Any, level: int | None) -> None:
        """A trail observer (the runner's)."""
        rec = to_record(cmd, level)
        if rec is not None:
            self.apply(rec)

    def apply(self, rec: Record) -> None:
        """Fold one record into the shift."""
        kind = rec["kind"]
        if kind == "resumed":
            self._resumed(rec)  # before its `t` moves last_t past the downtime
        t = rec.get("t")
        if t is not None:
            self.last_t = max(self.last_t, t)
        job = self.current
        if kind == "job_started":
            if job is not None and job["_end"] is None and job["job"] == rec["job"] \
                    and job["_position"] == rec["position"]:
                return  # the same job started again after a resume: it goes on
            self._t0 = t
            self._open = {}
            self.jobs.append({"job": rec["job"], "plan": rec["plan"], "timeline": [],
                              "messages": [], "makespan": 0.0,
                              "idle": {"human": 0.0, "robot": 0.0}, "metrics": {},
                              "_t0": t, "_end": None, "_position": rec["position"]})
            self.jobs[-1]["messages"] += self._plant  # what the plant asked before the job
            self._plant = []
        elif kind == "task_started" and job is not None:
            opened = self._open.get(rec["agent"])
            if opened is not None and opened["task"] == rec["task"]:
                return  # confirmed again after a resume: the first start stands
            entry = {"task": rec["task"], "agent": rec["agent"], "level": rec["level"],
                     "start": _r(t - self._t0), "end": None, "outcome": None}
            job["timeline"].append(entry)
            self._open[rec["agent"]] = entry
        elif kind == "task_ended":
            entry = self._open.pop(rec["agent"], None)
            if entry is not None:
                entry["end"] = _r(t - self._t0)
                entry["outcome"] = rec["outcome"]
            down = self._down_ended.pop(rec["agent"], None)
            if entry is None and down is not None and down["task"] == rec["task"]:
                down["outcome"] = rec["outcome"]  # its end happened while we were down
        elif kind == "rest" and job is not None:  # the plan's pause: the human rests
            entry = {"task": "pause", "agent": Agent.HUMAN.value, "level": rec["level"],
                     "start": _r(t - self._t0), "end": None, "outcome": "pause"}
            if rec.get("reason"):
                entry["reason"] = rec["reason"]
            job["timeline"].append(entry)
            job["_rest"] = entry
        elif kind == "hold" and job is not None:  # the job paused: panel lost, stop, e-stop
            job.setdefault("pauses", []).append({"why": rec["why"], "reason": rec.get("reason"),
                                                 "start": _r(t - self._t0), "end": None})
        elif kind == "release" and job is not None:
            for p in job.get("pauses", []):
                if p["why"] == rec["why"] and p["end"] is None:
                    p["end"] = _r(t - self._t0)
        elif kind == "reply" and job is not None:
            self._message(rec)
        elif kind == "opcua_call":
            self._plant_call(rec, job)
        elif kind == "job_ended" and job is not None:
            self._end_rest(job, t)
            job["_end"] = t
            job["metrics"] = {k: _r(v) for k, v in rec["metrics"].items()}
            self.state = state_from_json(rec["state"])
        elif kind == "fault":
            self.fault = rec["reason"]
            if rec.get("state") is not None:
                self.state = state_from_json(rec["state"])
            if job is not None:
                self._end_rest(job, t)
                job["fault"] = rec["reason"]
                job["_end"] = t
                if rec.get("metrics") is not None:
                    job["metrics"] = {k: _r(v) for k, v in rec["metrics"].items()}
        elif kind == "robot_dashboard":  # the controller's actions at the robot (DESIGN §8)
            self.dashboard.append({k: rec.get(k, True) if k == "ok" else rec.get(k)
                                   for k in ("t", "command", "reply", "ok")})
        elif kind == "panel_emcy":  # the panel's EMCYs (DESIGN §7.2: shown in the report)
            self.emergencies.append({k: rec.get(k) for k in ("t", "code", "register",
                                                             "description", "data")})
        elif kind == "shift_ended":
            self.ended = True
            self.state = state_from_json(rec["state"])

    def _resumed(self, rec: Record) -> None:
        """A restart: what was open when the controller went down and is not carried on
        (the robot's adopted task, the human's task in hand) ended at or before the restart
        — the record says so (`end_known`: false, ended at the last moment known running),
        never an overlap with what comes next. An adopted task that finished while down
        ends there too; its outcome comes with the robot's word on it."""
        last = rec.get("last_t", self.last_t)
        d = rec.get("downtime")
        if d is not None:
            self.downtime.append({"start": _r(d["start"]), "end": _r(d["end"]),
                                  "clock": d.get("clock"), "capped": d.get("capped")})
        in_hand = rec.get("in_hand") or {}
        for agent, entry in list(self._open.items()):
            goes_on = (entry["task"] == rec.get("adopted") and not rec.get("adopted_finished")
                       if agent == Agent.ROBOT.value
                       else entry["task"] == in_hand.get(agent))
            if goes_on:
                continue
            del self._open[agent]
            entry["end"] = _r(max(last - self._t0, entry["start"]))
            entry["end_known"] = False
            entry["outcome"] = entry["outcome"] or (
                "home" if entry["task"] == "home" else "aborted")
            if agent == Agent.ROBOT.value and entry["task"] == rec.get("adopted"):
                self._down_ended[agent] = entry

    def _end_rest(self, job: dict[str, Any], t: float) -> None:
        """The plan's pause ends with the job (or the fault that cut it short)."""
        entry = job.pop("_rest", None)
        if entry is not None and entry["end"] is None:
            entry["end"] = _r(t - job["_t0"])

    def _message(self, rec: Record) -> None:
        via = rec.get("via")
        if rec["message"] in ("done", "interrupted") and rec["accepted"] and not via:
            return  # a finished task is in the timeline; only refused dones are messages
        entry = {"time": _r(rec["msg_time"] - self._t0), "source": rec["source"],
                 "message": rec["message"], "task": rec["task"],
                 "result": "accepted" if rec["accepted"] else "refused",
                 "reason": rec["reason"], "code": rec["code"]}
        if via:  # a screen press (DESIGN §12): in the report, even an accepted done
            entry["via"] = via
        self.current["messages"].append(entry)  # type: ignore[index]

    def _plant_call(self, rec: Record, job: dict[str, Any] | None) -> None:
        """A plant's method call (DESIGN §12): a message with "source": "opcua", the user,
        the method, its arguments and the result; before any job it waits for the first."""
        t0 = job["_t0"] if job is not None else rec["t"]
        msg = {"time": _r(rec["t"] - t0), "source": "opcua", "message": rec["method"],
               "task": None, "result": "accepted" if rec["accepted"] else "refused",
               "reason": rec["reason"], "user": rec["user"], "method": rec["method"],
               "arguments": rec["arguments"], "status": rec["status"]}
        if job is not None and job["_end"] is None:
            job["messages"].append(msg)
        elif job is not None and not rec["accepted"]:
            job["messages"].append(msg)  # refused after the last job: it stays with it
        else:
            self._plant.append(msg)

    def result(self, now: float) -> dict[str, Any]:
        """The JSON object of `sim --json`."""
        jobs = []
        total = 0.0
        for j in self.jobs:
            end = j["_end"] if j["_end"] is not None else now
            makespan = max(0.0, end - j["_t0"])
            timeline = [dict(e) for e in j["timeline"]]
            for e in timeline:  # an entry cut by the end of the run (fault)
                if e["end"] is None:
                    e["end"], e["outcome"] = _r(makespan), "aborted"
            out = {k: v for k, v in j.items() if not k.startswith("_")}
            out["timeline"] = timeline
            out["makespan"] = _r(makespan)
            out["idle"] = {a.value: _r(max(0.0, makespan - _busy(timeline, a, makespan)))
                           for a in (Agent.HUMAN, Agent.ROBOT)}
            if not out["metrics"]:
                out["metrics"] = {m.name: _r(self.state.get(m.name).k0)
                                  for m in self.cell.metrics}
            total += makespan
            jobs.append(out)
        shift: dict[str, Any] = {
            "makespan": _r(total),
            "metrics": {m.name: _r(self.state.get(m.name).k0) for m in self.cell.metrics},
        }
        if self.fault is not None:
            shift["fault"] = self.fault
        if self.emergencies:
            shift["panel_emergencies"] = list(self.emergencies)
        if self.downtime:
            shift["downtime"] = list(self.downtime)
        if self.dashboard:
            shift["dashboard"] = list(self.dashboard)
        if self._plant:  # the plant's calls no job has followed yet
            shift["messages"] = list(self._plant)
        return {"jobs": jobs, "shift": shift}


def _busy(timeline: list[dict[str, Any]], agent: Agent, makespan: float) -> float:
    """Work time: the plan's pause is rest, so it counts as idle."""
    return sum(max(0.0, min(e["end"], makespan) - e["start"]) for e in timeline
               if e["agent"] == agent.value and e["end"] is not None
               and e["outcome"] != "pause")


def recorded_shift(cell: Cell, cell_name: str, records: list[dict[str, Any]],
                   shift: int | None) -> dict[str, Any]:
    """The shift a journal recorded (`cellctl report`), in the `sim --json` shape, with what
    the journal says of itself: its cell, its records, the shift's number, complete, stops."""
    rec = Recorder(cell)
    for r in records:
        rec.apply(r)
    result = rec.result(rec.last_t)
    result["journal"] = {"cell": cell_name, "records": len(records),
                         "shift": records[0].get("_shift") if records else shift,
                         "complete": rec.ended, "stops": sum(r["kind"] == "stopped"
                                                             for r in records)}
    return result
