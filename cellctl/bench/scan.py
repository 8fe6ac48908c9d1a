"""`bench` part `scan`: the scan cycle on the wall clock (DESIGN §9: 10 ms, p99 jitter ≤ 1 ms).

Two measurements: the loop on the in-process simulated cell (below), and under `live` the
controller with the buses live while the planning worker solves a 20-task job (bench/bus.py),
with the longest gap in the controller's heartbeat heard on the bus (`heartbeat_gap_max_ms`).

The paper's cell runs on the in-process simulated cell with a real clock for a few seconds:
each scan's lateness after its absolute deadline is the jitter; a scan later than a whole
period is an overrun. J1's plan is made before the clock starts, so the figure is the scan
loop's own (a plan between jobs is a planned pause, not jitter).
"""

from __future__ import annotations

import statistics

from cellctl.core.assignment.solve import solve_job
from cellctl.core.cellfile import load_cell
from cellctl.core.scenario import NOMINAL
from cellctl.examples import PAPER_CELL  # noqa: E402 - package data, also in a wheel
from cellctl.runtime.scan.clock import RealClock
from cellctl.runtime.scan.loop import ScanRunner
from cellctl.runtime.sim.simulate import fixed_planner, milp_planner
from cellctl.runtime.sim.world import SimWorld
from cellctl.runtime.sim.wrist import sim_monitor


def run(quick: bool) -> dict:
    cell = load_cell(PAPER_CELL)
    first = cell.shift[0]
    planner = fixed_planner({first: solve_job(cell, first)}, then=milp_planner)
    world = SimWorld(cell, NOMINAL)
    runner = ScanRunner(cell, world, RealClock(), planner, sim_monitor(cell, world),
                        max_time_s=1.0 if quick else 5.0)
    runner.run()
    late_ms = sorted(x * 1e3 for x in runner.stats.lateness)
    return {
        "period_ms": cell.scan_period_ms,
        "jitter_p99_ms": late_ms[int(0.99 * (len(late_ms) - 1))] if late_ms else 0.0,
        "jitter_median_ms": statistics.median(late_ms) if late_ms else 0.0,
        "jitter_max_ms": late_ms[-1] if late_ms else 0.0,
        "overruns": runner.stats.overruns,
        "scans": runner.stats.scans,
        **_live(quick),
    }


def _live(quick: bool) -> dict:
    """The same loop with the buses live and a plan being solved (bench part `bus`'s
    session): the jitter then, and the controller's heartbeat gap heard on the bus."""
    from cellctl.bench.bus import session

    live = session(quick)["scan"]
    return {"heartbeat_gap_max_ms": live["heartbeat_gap_max_ms"], "live": live}

