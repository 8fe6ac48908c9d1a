"""The study's families of variation: seeded real times and operator/robot events per shift.

Each family turns (cell, shift seed) into a Scenario (DESIGN §5): the same scenario is run
under every policy, so the policies are compared on paired shifts. Factors are per task and
lognormal (a person's times are skewed to the slow side), with the mean named by the family:

- slow: humans slower than nominal (mean 1.3);
- spread: humans faster and slower (mean 1.0);
- robot: a slow robot (mean 1.25) that fails some tasks (the human takes them over);
- delegate: the operator hands one or two tasks in hand to the robot at a random moment.

Random cells (10–20 tasks, randomjobs.py) give a family of cells on which the paper's cell's
special shape (the human's own chain is the bottleneck) does not decide the outcome.
"""

from __future__ import annotations

import math
import random
from collections.abc import Iterator

from cellctl.core.model import Agent, Cell
from cellctl.core.randomjobs import random_cell
from cellctl.core.scenario import Scenario, ScenarioEvent, Trigger

FAMILIES = ("slow", "spread", "robot", "delegate")
RANDOM_SIZES = (10, 20)  # tasks per random cell, inclusive


def _lognormal(rng: random.Random, mean: float, sigma: float) -> float:
    """A lognormal factor with the given mean (not median)."""
    return rng.lognormvariate(math.log(mean) - sigma * sigma / 2.0, sigma)


def _factors(rng: random.Random, cell: Cell, agent: Agent, mean: float, sigma: float
             ) -> dict[str, float]:
    out = {}
    for name, t in cell.tasks.items():
        if t.able(agent):
            out[name] = round(t.time(agent) * _lognormal(rng, mean, sigma), 3)
    return out


FitSpec = tuple[str, str, float, float]  # task, agent, log-mean, log-sd (study_fits.Fit)


def shift_scenario(cell: Cell, family: str, seed: int,
                   fits: tuple[FitSpec, ...] = ()) -> Scenario:
    """The real times and events of one shift of `family` on `cell` (deterministic).

    `fits` (durations fitted from journals, `--durations-from`): those tasks' times by those
    agents are drawn from their lognormal instead (a stream of their own, so the other tasks
    keep the family's draws); the family's events stay."""
    if family not in FAMILIES:
        raise ValueError(f"unknown study family {family!r} (one of {', '.join(FAMILIES)})")
    rng = random.Random(f"study-{family}-{cell.name}-{seed}")
    robot: dict[str, float] = {}
    events: list[ScenarioEvent] = []
    if family == "slow":
        human = _factors(rng, cell, Agent.HUMAN, 1.3, 0.25)
    elif family == "spread":
        human = _factors(rng, cell, Agent.HUMAN, 1.0, 0.3)
    elif family == "robot":
        human = _factors(rng, cell, Agent.HUMAN, 1.0, 0.15)
        robot = _factors(rng, cell, Agent.ROBOT, 1.25, 0.2)
        events = list(_robot_fails(rng, cell, robot))
    else:
        human = _factors(rng, cell, Agent.HUMAN, 1.0, 0.2)
        events = list(_delegates(rng, cell, human))
    if fits:
        fit_rng = random.Random(f"study-fit-{family}-{cell.name}-{seed}")
        for task, agent, mu, sigma in fits:
            value = round(math.exp(fit_rng.gauss(mu, sigma) if sigma > 0 else mu), 3)
            if task in cell.tasks:
                (human if agent == Agent.HUMAN.value else robot)[task] = value
    return Scenario(seed=seed, human_durations=human, robot_durations=robot,
                    events=tuple(events))


def _both_able(cell: Cell, job: str) -> list[str]:
    return [t for t in cell.jobs[job].tasks
            if cell.tasks[t].able(Agent.HUMAN) and cell.tasks[t].able(Agent.ROBOT)]


def _robot_fails(rng: random.Random, cell: Cell, robot: dict[str, float]
                 ) -> Iterator[ScenarioEvent]:
    """Each task both can do fails with p = 0.15 part-way through, if the robot does it."""
    for job in dict.fromkeys(cell.shift):
        for t in _both_able(cell, job):
            if rng.random() < 0.15:
                yield ScenarioEvent(job=job, when=Trigger("on_start", task=t),
                                    source=Agent.ROBOT, message="fail", task=t,
                                    delay=round(rng.uniform(0.2, 0.8) * robot[t], 3))


def _delegates(rng: random.Random, cell: Cell, human: dict[str, float]
               ) -> Iterator[ScenarioEvent]:
    """One or two tasks both can do are handed to the robot part-way, if the human has them."""
    for job in dict.fromkeys(cell.shift):
        both = _both_able(cell, job)
        for t in rng.sample(both, k=min(len(both), rng.choice((1, 2)))):
            yield ScenarioEvent(job=job, when=Trigger("on_start", task=t),
                                source=Agent.HUMAN, message="delegate", task=t,
                                delay=round(rng.uniform(0.1, 0.6) * human[t], 3))


def study_random_cell(seed: int) -> Cell:
    """Random cell number `seed` of the study's family (its size drawn from the seed)."""
    lo, hi = RANDOM_SIZES
    n = random.Random(f"study-cell-{seed}").randint(lo, hi)
    return random_cell(n, seed)
