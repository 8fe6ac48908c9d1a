"""Fixtures for the execution tests: the paper's cell and plan, small hand-made cells."""

from __future__ import annotations

import logging
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
import structlog

from cellctl.core.cellfile import load_cell, parse_cell
from cellctl.core.model import Cell, Plan
from cellctl.core.scenario import Scenario, parse_scenario
from cellctl.core.score import cell_time, nominal_levels

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
sys.path.insert(0, str(Path(__file__).resolve().parent))  # helpers: exec_cases


@pytest.fixture(autouse=True, scope="session")
def _quiet_logs() -> None:
    structlog.configure(
        processors=[structlog.processors.JSONRenderer()],
        wrapper_class=structlog.make_filtering_bound_logger(logging.WARNING),
        logger_factory=structlog.PrintLoggerFactory(),
        cache_logger_on_first_use=False,
    )


def make_plan(cell: Cell, job: str, human: list[list[str]], robot: list[list[str]]) -> Plan:
    """A plan written out by hand; each level's cycle time is its largest nominal load."""
    levels = nominal_levels(cell_time(cell), list(zip(human, robot, strict=True)))
    c = sum(lv.cycle_time for lv in levels)
    return Plan(job=job, status="optimal", objective=None, cycle_time=c, levels=levels,
                metrics={}, solver="hand", solve_time_s=0.0, gap=0.0)


@pytest.fixture(scope="session")
def paper_cell() -> Cell:
    return load_cell(EXAMPLES / "paper_cell.toml")


@pytest.fixture(scope="session")
def paper_j1(paper_cell: Cell) -> Plan:
    """The paper's plan for J1: S_H = {[T7,T8,T5],[T9]}, S_R = {[T3,T4,T6],[T1,T2]}."""
    return make_plan(paper_cell, "J1", [["T7", "T8", "T5"], ["T9"]],
                     [["T3", "T4", "T6"], ["T1", "T2"]])


@pytest.fixture(scope="session")
def scenario_of(paper_cell: Cell) -> Callable[..., Scenario]:
    def build(data: dict[str, Any], cell: Cell | None = None) -> Scenario:
        return parse_scenario(data, cell or paper_cell)

    return build


# A small cell with a task only the robot can do (R1) and one only the human can do (H1).
SMALL_CELL = {
    "cell": {"name": "small", "scan_period_ms": 10},
    "tasks": {
        "A": {"robot": {"time": 10, "cost": 0.1}, "human": {"time": 12, "cost": 0.4}},
        "R1": {"robot": {"time": 8, "cost": 0.1}, "human": {"able": False}},
        "H1": {"robot": {"able": False}, "human": {"time": 20, "cost": 0.4}},
        "B": {"robot": {"time": 6, "cost": 0.1}, "human": {"time": 6, "cost": 0.4},
              "after": ["A"]},
    },
    "jobs": {"J": {"tasks": ["A", "R1", "H1", "B"]}},
    "shift": {"jobs": ["J"]},
}


@pytest.fixture(scope="session")
def small_cell() -> Cell:
    return parse_cell(SMALL_CELL)


@pytest.fixture(scope="session")
def plan_of() -> Callable[..., Plan]:
    return make_plan


@pytest.fixture(scope="session")
def examples() -> Path:
    return EXAMPLES


@pytest.fixture(scope="session")
def small_cell_data() -> dict[str, Any]:
    return SMALL_CELL
