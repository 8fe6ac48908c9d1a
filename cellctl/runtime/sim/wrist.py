"""monitorH on the simulated cell: the real OE-DTW monitor, fed the simulated human's wrists.

With `[monitoring] method = "oedtw"` and templates on disk, `cellctl sim` does not hand the
scheduler the simulated human's true progress: the simulated human moves its wrists with the
motion model (sim_bus.human_motion, the frames the sim-panel operator would stream), and each
time the scheduler asks for the remaining time, the frames produced up to that instant (virtual
or accelerated time) are fed to an OEDTWMonitor, as the wrist-stream driver would feed it on the
real cell. Each answer is kept in `trace`, so a run can be checked against the truth.
"""

from __future__ import annotations

from dataclasses import dataclass

from cellctl import logs
from cellctl.core.model import Cell
from cellctl.core.monitoring.monitor import HumanMonitor, ProgressMonitor
from cellctl.core.monitoring.oedtw_monitor import OEDTWMonitor
from cellctl.monitoring.references import load_cell_references
from cellctl.runtime.sim.world import SimWorld
from sim_bus.human_motion import cell_templates

_log = logs.get_logger("cellctl.runtime.sim.wrist", agent="human")


@dataclass(frozen=True)
class Estimate:
    """One answer to the scheduler: task, seconds since it began, remaining, OE-DTW progress."""

    task: str
    elapsed: float
    remaining: float
    progress: float | None


class WristMonitor:
    """HumanMonitor: OEDTWMonitor on the frames the simulated human has produced so far."""

    def __init__(self, world: SimWorld, monitor: OEDTWMonitor) -> None:
        self.world = world
        self.monitor = monitor
        self.trace: list[Estimate] = []
        self._motion: int | None = None  # which execution the monitor is on
        self._sent = 0  # frames of it fed so far

    def remaining(self, task: str, nominal: float, elapsed: float) -> float:
        self._feed(task, elapsed)
        r = self.monitor.remaining(task, nominal, elapsed)
        self.trace.append(Estimate(task, elapsed, r, self.monitor.progress(task, elapsed)))
        return r

    def task_done(self, task: str, nominal: float, duration: float) -> None:
        self.monitor.task_done(task, nominal, duration)

    def _feed(self, task: str, elapsed: float) -> None:
        m = self.world.human_motion()
        if m is None or m.task != task:
            return  # not the human's task in hand: the monitor falls back to elapsed time
        if m.serial != self._motion:
            self._motion, self._sent = m.serial, 0
            self.monitor.start(task, m.start)
        times, frames = m.execution.times, m.execution.frames
        until = elapsed + 1e-9
        while self._sent < len(times) and times[self._sent] <= until:
            self.monitor.feed(frames[self._sent], m.start + float(times[self._sent]))
            self._sent += 1


def sim_monitor(cell: Cell, world: SimWorld) -> HumanMonitor:
    """The monitor `cellctl sim` gives the scheduler.

    OE-DTW on the simulated wrists when the cell asks for it and has templates; otherwise
    the configured estimator on the simulated human's true progress (DESIGN §3.6)."""
    cfg = cell.monitoring
    if cfg.method == "oedtw":
        refs = load_cell_references(cell)
        if refs:
            world.enable_wrists(cell_templates(cell))
            _log.info("simulated wrists feed the OE-DTW monitor", tasks=sorted(refs))
            return WristMonitor(world, OEDTWMonitor(refs, method=cfg.remaining))
        _log.warning("monitoring.method = oedtw but no templates: the simulated human's "
                     "true progress stands in", references=str(cfg.references))
    return ProgressMonitor(world.progress, method=cfg.remaining)
