"""The domain model: tasks, jobs, agents, job-quality metrics, nominal schedules.

Plain typed classes with no I/O, shared by the planner, the scheduler, the statecharts and the
simulators. Names follow the paper: a *job* is a set of *tasks* with precedences, a *plan* is
the nominal schedule S_H, S_R split into *levels*.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from enum import StrEnum
from pathlib import Path
from typing import Any, Literal


class Agent(StrEnum):
    """The two agents of the cell, A = {H, R}."""

    HUMAN = "human"
    ROBOT = "robot"

    @property
    def other(self) -> Agent:
        return Agent.ROBOT if self is Agent.HUMAN else Agent.HUMAN


AGENTS: tuple[Agent, Agent] = (Agent.HUMAN, Agent.ROBOT)

MetricKind = Literal["average", "summed"]


@dataclass(frozen=True)
class Capability:
    """What one agent knows about one task: able or not, nominal time t_ai, cost w_ai."""

    able: bool
    time: float | None = None
    cost: float = 0.0
    program: int | None = None  # the robot program number (robot side only)


@dataclass(frozen=True)
class Task:
    name: str
    number: int  # the task number on the wire (panel frames, robot log)
    description: str = ""
    human: Capability = Capability(able=False)
    robot: Capability = Capability(able=False)
    loads: Mapping[str, float] = field(default_factory=dict)  # k_im per metric name
    after: tuple[str, ...] = ()  # predecessors

    def capability(self, agent: Agent) -> Capability:
        return self.human if agent is Agent.HUMAN else self.robot

    def able(self, agent: Agent) -> bool:
        return self.capability(agent).able

    def time(self, agent: Agent) -> float:
        """Nominal time t_ai; only defined for an able agent."""
        t = self.capability(agent).time
        if t is None:
            raise ValueError(f"task {self.name}: {agent} is not able to do it")
        return t

    def cost(self, agent: Agent) -> float:
        return self.capability(agent).cost

    def load(self, metric: str) -> float:
        return float(self.loads.get(metric, 0.0))


@dataclass(frozen=True)
class Metric:
    """A job-quality metric (paper Sec. V): summed K_m or time-averaged K_m,av."""

    name: str
    kind: MetricKind
    bound: float
    window_s: float | None = None  # None: the whole shift


@dataclass(frozen=True)
class Job:
    name: str
    tasks: tuple[str, ...]


@dataclass(frozen=True)
class AssignmentConfig:
    solver: str = "cbc"
    time_limit_s: float = 5.0
    formulation: str = "strong"  # strong | plain


@dataclass(frozen=True)
class MonitoringConfig:
    method: str = "elapsed"  # oedtw | elapsed
    remaining: str = "paced"  # rate | nominal | weighted | paced (never worse than nominal, §9)
    stream: str | None = None
    references: Path | None = None


RESCHEDULE_POLICIES = ("paper", "off", "scaled", "ahead", "fill")
REST_MODES = ("real", "plan")


@dataclass(frozen=True)
class SchedulerConfig:
    """`[scheduler]` (DESIGN §3.4, §4): how the Dynamic Scheduler relaxes the level barrier.

    reschedule: "paper" (Alg. 2), "off" (plain level by level), "scaled" (Alg. 2 with the
    human's later tasks scaled by the pace observed so far in the job), "ahead" (the robot
    takes its next task of a later level, in its order, as soon as it has none left in the
    level), "fill" ("ahead", and while the robot's next task waits for the human, later
    robot tasks that are ready and fit before it run first). lookahead: the human goes ahead
    too when the robot still works in the level; "fill" with it (the default) also orders both
    agents' remaining work by a list schedule at the pace so far when the draws agree
    (scheduler/reorder.py). rest: "real" — the job's end rest lasts as
    long as the average metrics need at the real durations; "plan" — the plan's pause (the
    job ends at its c at the earliest, the paper).
    """

    reschedule: str = "fill"  # the default by `cellctl study` (DESIGN §9); "paper": Alg. 2
    lookahead: bool = True
    rest: str = "real"  # real | plan (DESIGN §3.4, §12)


@dataclass(frozen=True)
class Cell:
    """A validated cell file. Hardware sections stay raw dicts for the drivers to read."""

    name: str
    tasks: Mapping[str, Task]  # in file order
    jobs: Mapping[str, Job]
    shift: tuple[str, ...]
    metrics: tuple[Metric, ...] = ()
    scan_period_ms: float = 10.0
    assignment: AssignmentConfig = AssignmentConfig()
    monitoring: MonitoringConfig = MonitoringConfig()
    scheduler: SchedulerConfig = SchedulerConfig()
    robot: Mapping[str, Any] | None = None
    panel: Mapping[str, Any] | None = None
    journal: Mapping[str, Any] | None = None
    screen: Mapping[str, Any] | None = None  # the operator screen (DESIGN §8)
    path: Path | None = None
    opcua: Mapping[str, Any] | None = None  # `[opcua]`, the plant's conduit (DESIGN §8)

    def job(self, name: str) -> Job:
        return self.jobs[name]

    def job_tasks(self, job: str | Job) -> list[Task]:
        j = self.jobs[job] if isinstance(job, str) else job
        return [self.tasks[t] for t in j.tasks]

    def predecessors(self, job: str | Job) -> dict[str, tuple[str, ...]]:
        """Each job task's predecessors inside the job (a job ignores the ones it lacks),
        in job order: the one place a job's precedences are read from its tasks' `after`."""
        j = self.jobs[job] if isinstance(job, str) else job
        names = set(j.tasks)
        return {t: tuple(p for p in self.tasks[t].after if p in names) for t in j.tasks}

    def task_by_number(self, number: int) -> Task | None:
        for t in self.tasks.values():
            if t.number == number:
                return t
        return None

    def metric(self, name: str) -> Metric:
        for m in self.metrics:
            if m.name == name:
                return m
        raise KeyError(name)


@dataclass(frozen=True)
class MetricState:
    """The job-quality state of one metric carried from job to job: K_m0, t_e, t_m."""

    k0: float = 0.0
    t_e: float = 0.0
    t_m: float = 0.0


Stretch = tuple[float, float]  # one finished job in a metric's window: (its c, its load)


@dataclass(frozen=True)
class JobQualityState:
    """The shift's job-quality state that the next job's plan starts from.

    `recent` keeps, for each metric with a window, the jobs that still reach into it (oldest
    first), so the next updateJQ can slide the window; whole-shift metrics need none.
    """

    metrics: Mapping[str, MetricState] = field(default_factory=dict)
    recent: Mapping[str, tuple[Stretch, ...]] = field(default_factory=dict)

    def get(self, name: str) -> MetricState:
        return self.metrics.get(name, MetricState())


@dataclass(frozen=True)
class Level:
    """One level of the nominal schedule: the ordered tasks of each agent and the cycle time."""

    cycle_time: float
    human: tuple[str, ...] = ()
    robot: tuple[str, ...] = ()

    def tasks(self, agent: Agent) -> tuple[str, ...]:
        return self.human if agent is Agent.HUMAN else self.robot


@dataclass(frozen=True)
class MetricValue:
    kind: MetricKind
    value: float
    bound: float


PlanStatus = Literal["optimal", "feasible", "infeasible", "error"]


@dataclass(frozen=True)
class Plan:
    """The Task Assignment layer's output for one job (DESIGN §6 `plan --json`)."""

    job: str
    status: PlanStatus
    objective: float | None
    cycle_time: float | None
    levels: tuple[Level, ...]
    metrics: Mapping[str, MetricValue]
    solver: str
    solve_time_s: float
    gap: float | None
    reason: str | None = None

    @classmethod
    def scored(cls, job: str, status: PlanStatus, levels: tuple[Level, ...], objective: float,
               metrics: Mapping[str, MetricValue], *, solver: str, solve_time_s: float,
               gap: float | None) -> Plan:
        """A plan found: its cycle time the sum of its levels' (the score's, core/score.py)."""
        return cls(job=job, status=status, objective=objective,
                   cycle_time=sum(lv.cycle_time for lv in levels), levels=levels,
                   metrics=metrics, solver=solver, solve_time_s=solve_time_s, gap=gap)

    @classmethod
    def none(cls, job: str, status: PlanStatus, reason: str, *, solver: str,
             solve_time_s: float = 0.0) -> Plan:
        """No plan for `job` (infeasible, or an error), with the reason the cell faults with."""
        return cls(job=job, status=status, objective=None, cycle_time=None, levels=(),
                   metrics={}, solver=solver, solve_time_s=solve_time_s, gap=None,
                   reason=reason)

    @property
    def ok(self) -> bool:
        return self.status in ("optimal", "feasible")

    def agent_of(self, task: str) -> Agent | None:
        for lv in self.levels:
            if task in lv.human:
                return Agent.HUMAN
            if task in lv.robot:
                return Agent.ROBOT
        return None

    def to_json(self) -> dict[str, Any]:
        d: dict[str, Any] = {
            "job": self.job,
            "status": self.status,
            "objective": self.objective,
            "cycle_time": self.cycle_time,
            "levels": [
                {"cycle_time": lv.cycle_time, "human": list(lv.human), "robot": list(lv.robot)}
                for lv in self.levels
            ],
            "metrics": {
                n: {"kind": v.kind, "value": v.value, "bound": v.bound}
                for n, v in self.metrics.items()
            },
            "solver": self.solver,
            "solve_time_s": self.solve_time_s,
            "gap": self.gap,
        }
        if self.reason is not None:
            d["reason"] = self.reason
        return d

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> Plan:
        """The inverse of `to_json` (a journal's plan, read back on resume)."""
        return cls(
            job=d["job"], status=d["status"], objective=d["objective"],
            cycle_time=d["cycle_time"],
            levels=tuple(Level(cycle_time=lv["cycle_time"], human=tuple(lv["human"]),
                               robot=tuple(lv["robot"])) for lv in d["levels"]),
            metrics={n: MetricValue(v["kind"], v["value"], v["bound"])
                     for n, v in d["metrics"].items()},
            solver=d["solver"], solve_time_s=d["solve_time_s"], gap=d["gap"],
            reason=d.get("reason"))


# What plans a job from the shift's job quality so far: the MILP, a fixed plan, a scenario's.
Planner = Callable[[Cell, str, JobQualityState], Plan]
