"""The cell's statechart: shift → job (plan → level loop → job end → job-quality update) → next.

It owns the Dynamic Scheduler's state for the running job and, on every `scan`, runs one step of
Alg. 1 (the pure core's `step`) on the messages the agent charts forwarded. The step's loop
decisions (level started, job done, fault) are triggers of this machine, so the chart drawn is
the loop run; its other actions become directives, replies and trail records. After a job,
updateJQ folds the real human durations and the real c into the shift state, and the next plan
is asked for from it. An emergency stop pauses the job; a refused robot delegate or an
infeasible plan puts the cell in fault, with the reason.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from typing import Any, ClassVar

from cellctl.core.jobquality import HumanWork
from cellctl.core.model import Agent, Cell, JobQualityState, Plan
from cellctl.core.rest import RestEnd, rest_end
from cellctl.core.scheduler import execution as ex_
from cellctl.core.scheduler.dynamic import ScanInputs, reschedule_live, step
from cellctl.core.scheduler.execution import Context, Execution, context
from cellctl.core.scheduler.schedule import from_plan
from statecharts.base import Chart
from statecharts.cell_holds import Holds
from statecharts.cell_quality import JobQuality
from statecharts.cell_resume import Resume
from statecharts.cell_view import CellView
from statecharts.commands import (
    Answered,
    Directive,
    Finish,
    Halt,
    JobStarted,
    PlanJob,
    RescheduledAt,
    Rest,
    ShiftEnded,
)


class CellChart(Holds, JobQuality, Resume, CellView, Chart):
    """The shift's and the job's level loop; its holds, job-quality fold, journal resume and
    view are mixins (statecharts/cell_*.py), each one concept."""

    NAME: ClassVar[str] = "cell"
    INITIAL: ClassVar[str] = "idle"
    STATES: ClassVar[list[Any]] = [
        "idle",
        {"name": "job", "children": ["planning", "level", "paused", "rest",
                                     {"name": "end", "on_enter": "queue_evaluate"}, "quality"],
         "initial": "planning"},
        "ended", "fault",
    ]
    TRANSITIONS: ClassVar[list[dict[str, Any]]] = [
        {"trigger": "begin", "source": "idle", "dest": "job_planning", "after": "ask_plan"},
        {"trigger": "resumed", "source": "idle", "dest": "job_level", "after": "resume_job"},
        {"trigger": "planned", "source": "job_planning", "dest": "job_level",
         "conditions": "plan_ok", "after": "start_job"},
        {"trigger": "planned", "source": "job_planning", "dest": "fault",
         "unless": "plan_ok", "after": "plan_failed"},
        # the level loop: the scheduler's decisions (LOOP) and the holds are triggers
        {"trigger": "scan", "source": ["job_planning", "idle", "ended", "fault"], "dest": None,
         "after": "refuse_all"},
        {"trigger": "scan", "source": ["job_level", "job_paused"], "dest": None,
         "after": "run_scan"},
        {"trigger": "scan", "source": "job_rest", "dest": None, "after": "run_rest"},
        {"trigger": "level_started", "source": "job_level", "dest": "job_level",
         "after": "log_level"},
        {"trigger": "level_started", "source": "job_paused", "dest": "job_paused",
         "after": "log_level"},
        {"trigger": "pause", "source": "job_level", "dest": "job_paused"},
        {"trigger": "resume", "source": "job_paused", "dest": "job_level"},
        {"trigger": "job_done", "source": ["job_level", "job_paused"], "dest": "job_rest",
         "conditions": "rest_needed", "after": "start_rest"},
        {"trigger": "job_done", "source": ["job_level", "job_paused"], "dest": "job_end",
         "unless": "rest_needed"},
        {"trigger": "rest_over", "source": "job_rest", "dest": "job_end"},
        {"trigger": "evaluate", "source": "job_end", "dest": "job_quality",
         "after": "update_quality"},
        {"trigger": "next_job", "source": "job_quality", "dest": "job_planning",
         "conditions": "more_jobs", "after": "ask_plan"},
        {"trigger": "next_job", "source": "job_quality", "dest": "ended",
         "unless": "more_jobs", "after": "end_shift"},
        {"trigger": "fail", "source": ["idle", "job"], "dest": "fault", "after": "record_fault"},
    ]
    # the scheduler's decisions that move the level loop: triggers of the machine
    LOOP: ClassVar[dict[type, str]] = {ex_.LevelStarted: "level_started",
                                       ex_.JobDone: "job_done", ex_.Fault: "fail"}

    def __init__(self, cell: Cell, *, reschedule: bool = True,
                 state: JobQualityState | None = None) -> None:
        self.cell = cell
        self.reschedule = reschedule
        self.policy = cell.scheduler  # `[scheduler]`; reschedule=False turns it all off
        self.jq = state or JobQualityState()
        self.position = 0  # the job's position in the shift, from 0
        self.ctx: Context | None = None
        self.ex: Execution | None = None
        self.plan: Plan | None = None
        self.t0 = 0.0
        self.rest_until: float | None = None
        self.rest_due: RestEnd | None = None
        self.rest_reason = ""
        self.started: dict[str, float] = {}
        self.work: list[HumanWork] = []
        self.robot_work: list[tuple[str, float]] = []  # the robot's done tasks and times
        self.robot_started: dict[str, float] = {}
        self.robot_held = 0.0  # stop time within the robot's task in hand (this scan's)
        self.fault_reason: str | None = None
        self.under_way = False  # a job started and its quality not yet folded in
        self.holds: set[str] = set()  # why the job is paused: interrupted | panel | stop
        self.panel_lost: str | None = None  # why, while the panel's heartbeat is lost
        self.plant_hold: str | None = None  # the plant's Hold(reason), until its Release()
        self.shift: list[str] = list(cell.shift)  # the file's jobs and the ones queued since
        super().__init__()

    # guards -------------------------------------------------------------------------------
    def plan_ok(self, event: Any) -> bool:
        return bool(event.kwargs["plan"].ok)

    def more_jobs(self, event: Any) -> bool:
        return self.position + 1 < len(self.shift)

    @property
    def wake_at(self) -> float | None:
        """When the rest ends (the runner must scan then)."""
        return self.rest_until if self.is_job_rest() else None

    @property
    def live(self) -> bool:
        """Reschedule would run this scan: the runner must not skip scans now."""
        return (self.reschedule and self.is_job_level() and self.ex is not None
                and self.ctx is not None and reschedule_live(self.ex, self.ctx, self.policy))

    # callbacks ----------------------------------------------------------------------------
    def ask_plan(self, event: Any) -> None:
        if event.event.name == "next_job":
            self.position += 1
        self.job = self.shift[self.position]
        self.level = None
        self.emit(PlanJob(self.job, self.position + 1, self.jq))

    def plan_failed(self, event: Any) -> None:
        plan: Plan = event.kwargs["plan"]
        self.plan = plan
        self.t0, self.started, self.work = self.now, {}, []
        self.robot_work, self.robot_started = [], {}
        self.emit(JobStarted(plan.job, self.position + 1, plan, self.now))
        self._record_fault(self._no_plan(plan), None)

    def start_job(self, event: Any) -> None:
        plan: Plan = event.kwargs["plan"]
        self.plan = plan
        self.ctx = context(self.cell, plan.job)
        self.ex = Execution(schedule=from_plan(plan))
        self.t0 = self.now
        self.level = 0
        self.started, self.work = {}, []
        self.robot_work, self.robot_started = [], {}
        self.under_way = True
        self.emit(JobStarted(plan.job, self.position + 1, plan, self.now))
        self._step(ScanInputs(hold=self._hold_at_start()))

    # pauses -------------------------------------------------------------------------------
    def refuse_all(self, event: Any) -> None:
        """While the next job is planned (or no shift runs) every message is answered "not
        allowed now"."""
        inp: ScanInputs = event.kwargs["inputs"]
        what = self._not_now()
        for m in inp.messages:
            if m.source is Agent.HUMAN and m.kind in ("done", "delegate", "reassign"):
                self.emit(Answered(ex_.Answer(m, ex_.ReplyCode.NOT_ALLOWED_NOW,
                                           f"{what}: not allowed now",
                                           m.task), self.now, self.level))

    def run_scan(self, event: Any) -> None:
        inp: ScanInputs = event.kwargs["inputs"]
        msgs = tuple(m for m in inp.messages if m.kind != "cleared")  # the chart's own
        self._step(replace(inp, messages=msgs, hold=self.is_job_paused(),
                           pause_at_boundary=self._boundary_hold() is not None))
        self._interrupts(inp.messages)

    def _step(self, inp: ScanInputs) -> None:
        assert self.ex is not None and self.ctx is not None
        self.ex, actions = step(self.ex, self.ctx, replace(inp, human_pace=self._pace(),
                                                           robot_pace=self._robot_pace(inp)),
                                reschedule_on=self.reschedule, policy=self.policy)
        for a in actions:
            self._act(a)

    def _pace(self) -> float:
        """Real over nominal time of the human's tasks finished in this job (1 before any)."""
        assert self.ctx is not None
        nominal = sum(self.ctx.human_time.get(w.task, 0.0) for w in self.work)
        return sum(w.duration for w in self.work) / nominal if nominal > 0 else 1.0

    def _robot_pace(self, inp: ScanInputs) -> float:
        """Real over nominal time of the robot's tasks done in this job, this scan's included
        (the order is decided in the scan its task ends in; 1 before any)."""
        assert self.ctx is not None and self.ex is not None
        self.robot_held = inp.robot_held
        ending = {m.task: m.time - self.robot_started[m.task] - inp.robot_held
                  for m in inp.messages if m.source is Agent.ROBOT and m.kind == "done"
                  and m.task == self.ex.robot and m.task in self.robot_started}
        done = self.robot_work + list(ending.items())
        nominal = sum(self.ctx.robot_time.get(t, 0.0) for t, _ in done)
        return sum(d for _, d in done) / nominal if nominal > 0 else 1.0

    def _act(self, a: Any) -> None:
        """A loop decision becomes a trigger (queued behind this step); the rest is relayed."""
        if isinstance(a, ex_.LevelStarted):
            self.level = a.level  # what the rest of this step's actions are about
            self._hold_at_level()
        trigger = self.LOOP.get(type(a))
        if trigger is not None:
            self.trigger(trigger, action=a)
        else:
            self.RELAY[type(a)](self, a)

    def _answer(self, a: ex_.Answer) -> None:
        self.emit(Answered(a, self.now, self.level))
        if a.accepted and a.message.kind == "done" and a.message.source is Agent.HUMAN:
            start = self.started.pop(a.task, self.now)
            self.work.append(HumanWork(a.task or "", a.message.time - start))
            self.emit(Directive(Finish(a.task or "", a.message.time, self.level)))
        if a.accepted and a.message.kind == "done" and a.message.source is Agent.ROBOT:
            start = self.robot_started.pop(a.task or "", None)
            if start is not None:  # a protective stop's time is not the robot's pace
                self.robot_work.append((a.task or "", a.message.time - start - self.robot_held))

    def _assign(self, a: ex_.Assign) -> None:
        self.task, self.agent = a.task, a.agent.value
        if a.agent is Agent.HUMAN:
            self.started[a.task] = self.now
        else:
            self.robot_started[a.task] = self.now
        self.emit(Directive(a))

    def _withdraw(self, a: ex_.Withdraw) -> None:
        self.started.pop(a.task, None)
        self.emit(Directive(a))

    def _direct(self, a: ex_.AbortRobot | ex_.HomeRobot) -> None:
        self.emit(Directive(a))

    def _rescheduled(self, a: ex_.Rescheduled) -> None:
        self._log.info("reschedule", tasks=list(a.tasks), returned=list(a.returned),
                       t_res=round(a.t_res, 3), window=round(a.window, 3), **self.context())
        self.emit(RescheduledAt(a, self.now))

    def _went_ahead(self, a: ex_.WentAhead) -> None:
        self._log.info("went ahead", moved=list(a.tasks), by=a.why, **self.context())

    # the scheduler's other actions, each relayed by its own callback (by type, not by name)
    RELAY: ClassVar[dict[type, Callable[[CellChart, Any], None]]] = {
        ex_.Answer: _answer, ex_.Assign: _assign, ex_.Withdraw: _withdraw,
        ex_.AbortRobot: _direct, ex_.HomeRobot: _direct,
        ex_.Rescheduled: _rescheduled, ex_.WentAhead: _went_ahead}

    # the level loop's callbacks -------------------------------------------------------------
    def log_level(self, event: Any) -> None:
        self._log.info("level", **self.context())

    def _rest(self) -> RestEnd | None:
        """The job's end rest (DESIGN §3.4, `[scheduler] rest`): the plan's pause, or the rest
        the average metrics need at the real durations; None: the job ends now."""
        return rest_end(self.cell, self.plan, self.jq, self.work, self.now - self.t0,
                        self.policy.rest)

    def rest_needed(self, event: Any) -> bool:
        """The job may not end yet: a rest is due (the plan's c, or the real metrics')."""
        self.rest_due = self._rest()
        return self.rest_due is not None

    def start_rest(self, event: Any) -> None:
        assert self.rest_due is not None
        self.rest_until = self.t0 + self.rest_due.end
        self.rest_reason = self.rest_due.reason
        self._log.info("pause", until=round(self.rest_due.end, 3), reason=self.rest_reason,
                       **self.context())
        # the plan's pause keeps its timeline entry as the paper's runs have it (no reason)
        self.emit(Rest(self.now, self.rest_until,
                       self.rest_reason if self.policy.rest == "real" else ""))

    def run_rest(self, event: Any) -> None:
        """The rest (an average metric's bound): messages answered, no work."""
        inp: ScanInputs = event.kwargs["inputs"]
        self._step(replace(inp, hold=True))
        if self.rest_until is not None and self.now >= self.rest_until - 1e-9:
            self.rest_until = None
            self.rest_over()

    def record_fault(self, event: Any) -> None:
        """The cell stops: the scheduler's Fault (kwarg `action`) or a runner's `fail`
        (kwarg `reason`: a stall, a chart error)."""
        a = event.kwargs.get("action")
        if a is not None:
            self.task = a.task
        reason = a.reason if a is not None else event.kwargs.get("reason", "fault")
        self._record_fault(reason, None if a is None else a.task)

    def _record_fault(self, reason: str, task: str | None) -> None:
        self.fault_reason = reason
        self._emit_fault(reason, task)
        self.emit(Directive(Halt()))
        self._log.error("fault", reason=reason, **self.context())

    def queue_evaluate(self, event: Any) -> None:
        self.evaluate()

    def end_shift(self, event: Any) -> None:
        self.emit(ShiftEnded(self.now, self.jq))
