"""Run a shift on the in-process simulated cell (virtual or accelerated time).

Wires the pieces the way `cellctl sim` uses them: the cell and scenario, the planner (the MILP's
`solve_job` unless one is injected, e.g. a plan built by hand in a test; a scenario's
`[plans.JOB]` comes first), the simulated world, monitorH (OE-DTW on the simulated human's
wrists when the cell asks for it and has templates, else the configured remaining-time
estimator on the simulated human's true progress: simwrist.py), the three charts on the scan
runner, and the recorder that gives DESIGN §6's JSON.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from cellctl.core.model import Cell, JobQualityState, Plan, Planner
from cellctl.core.monitoring.monitor import HumanMonitor
from cellctl.core.scenario import NOMINAL, Scenario, ScenarioEvent
from cellctl.core.scheduler.given import given_plan
from cellctl.runtime.scan.clock import Clock, VirtualClock
from cellctl.runtime.scan.loop import ScanRunner, ScanStats
from cellctl.runtime.service.record import Recorder
from cellctl.runtime.sim.world import SimWorld
from cellctl.runtime.sim.wrist import sim_monitor


def milp_planner(cell: Cell, job: str, state: JobQualityState) -> Plan:
    """The Task Assignment layer (imported late: the simulator does not need the MILP)."""
    from cellctl.core.assignment.solve import solve_job

    return solve_job(cell, job, state)


def milp_or_no_plan(cell: Cell, job: str, state: JobQualityState) -> Plan:
    """The MILP, with a solver error turned into a plan with status "error" and a reason
    (`cellctl sim`: the job faults with it, the shift is still reported)."""
    try:
        return milp_planner(cell, job, state)
    except Exception as e:  # noqa: BLE001 — any solver failure is a job with no plan
        return Plan.none(job, "error", f"planner failed: {e}", solver=cell.assignment.solver)


def fixed_planner(plans: dict[str, Plan], then: Planner | None = None) -> Planner:
    """Plans given by hand per job (the first occurrence); other jobs go to `then`."""
    used: set[str] = set()

    def plan(cell: Cell, job: str, state: JobQualityState) -> Plan:
        if job in plans and job not in used:
            used.add(job)
            return plans[job]
        if then is None:
            raise KeyError(f"no plan given for job {job}")
        return then(cell, job, state)

    return plan


def pinned_plans(scenario: Scenario) -> Callable[[Cell, str, JobQualityState], Plan | None]:
    """The scenario's given plans (`[plans.JOB]`, each job's first occurrence); None for a
    job the scenario does not pin."""
    used: set[str] = set()

    def plan(cell: Cell, job: str, state: JobQualityState) -> Plan | None:
        if job in scenario.plans and job not in used:
            used.add(job)
            human, robot = scenario.plans[job]
            return given_plan(cell, job, human, robot, state)
        return None

    return plan


def scenario_planner(scenario: Scenario, then: Planner) -> Planner:
    """The scenario's given plans, else `then`."""
    if not scenario.plans:
        return then
    pinned = pinned_plans(scenario)

    def plan(cell: Cell, job: str, state: JobQualityState) -> Plan:
        given = pinned(cell, job, state)
        return given if given is not None else then(cell, job, state)

    return plan


@dataclass
class SimRun:
    result: dict[str, Any]
    stats: ScanStats
    plans_state: list[tuple[str, JobQualityState]]  # the state each job was planned from
    reschedules: list[Any]
    monitor: HumanMonitor | None = None  # what answered the scheduler's t_res
    world: SimWorld | None = None  # the simulated cell (its robot: the driver and the model)

    @property
    def ok(self) -> bool:
        return "fault" not in self.result["shift"]


def simulate(cell: Cell, scenario: Scenario = NOMINAL, *, planner: Planner | None = None,
             reschedule: bool = True, clock: Clock | None = None,
             max_time_s: float | None = None, screen: Any = None,
             attach: Callable[[ScanRunner], None] | None = None) -> SimRun:
    """Simulate the cell's shift; return the JSON of `sim --json` and the scan statistics.
    `attach` is given the runner before it runs (the OPC UA face of `sim --opcua`)."""
    planner = scenario_planner(scenario, planner or milp_planner)
    world = SimWorld(cell, scenario)
    monitor = sim_monitor(cell, world)
    runner = ScanRunner(cell, world, clock or VirtualClock(), planner, monitor,
                        reschedule=reschedule, max_time_s=max_time_s)
    rec = Recorder(cell)
    states: list[tuple[str, JobQualityState]] = []
    moves: list[Any] = []

    def observe(cmd: Any, level: int | None) -> None:
        from statecharts.commands import PlanJob, RescheduledAt

        if isinstance(cmd, PlanJob):
            states.append((cmd.job, cmd.state))
        elif isinstance(cmd, RescheduledAt):
            moves.append(cmd)
        rec.observe(cmd, level)

    runner.trail.observers.append(observe)
    if attach is not None:
        attach(runner)
    if screen is not None:  # the operator screen (sim --screen)
        from cellctl.runtime.sim.screen import attach_screen

        attach_screen(runner, world, screen)
    runner.run()
    result = rec.result(runner.now)
    mark_unfired(result, scenario, world.fired)
    return SimRun(result=result, stats=runner.stats, plans_state=states,
                  reschedules=moves, monitor=monitor, world=world)


def mark_unfired(result: dict[str, Any], scenario: Scenario, fired: set[int]) -> None:
    """Add `unfired` to each job whose scenario events never fired (an extension of §6).

    A list on the job rather than a refused message: an event that never fired sent nothing,
    so Communication never answered it; a message entry would claim a refusal (and a time and
    a reply code) that did not happen. Each entry names the event and why it did not fire.
    """
    seen: set[str] = set()
    for j in result["jobs"]:
        if j["job"] in seen:
            continue  # a job's events belong to its first occurrence (DESIGN §5)
        seen.add(j["job"])
        left = [ev for ev in scenario.events_for(j["job"]) if id(ev) not in fired]
        if left:
            j["unfired"] = [_unfired(ev, j["makespan"]) for ev in left]


def _unfired(ev: ScenarioEvent, makespan: float) -> dict[str, Any]:
    w = ev.when
    when: dict[str, Any] = {"at": w.at} if w.kind == "at" else {w.kind: w.task}
    if w.kind == "at":
        why = f"at = {w.at:g} s" + (f" + delay {ev.delay:g} s" if ev.delay else "")
    else:
        what = "done" if w.kind == "after_done" else "started"
        why = f"{w.task} was never {what}" + (f" (+ delay {ev.delay:g} s)" if ev.delay else "")
    return {"source": ev.source.value, "message": ev.message, "task": ev.task, "when": when,
            "reason": f"never fired: the job ended at {makespan:g} s ({why})"}
