"""monitorH on the wrist stream: one OpenEndDTW per task template behind the HumanMonitor face.

The runtime tells the monitor which task the human has started (`start`), feeds it every wrist
frame of the stream (`feed`), and the scheduler asks `remaining(task, nominal, elapsed)`. With no
template for the task, no frame yet, or a stream gone quiet, progress is None and the
elapsed-time fallback answers (DESIGN §3.6) — a dead camera must not stall rescheduling.

Frames carry the stream's timestamps: a gap of a few frame periods (dropped datagrams, a
tracker that lost the operator for a moment) is bridged by linear interpolation at the
template's frame rate, so that the query keeps the template's time base and the asymmetric
step pattern (at most two template frames per query frame) can keep up. Longer gaps, and the
time between `start(t0)` and the first frame (a tracker that found the operator late), are
passed to the estimator as frames lost: the template may have moved on by up to two frames for
each of them, which OpenEndDTW allows for instead of having to catch up.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from numpy.typing import ArrayLike

from cellctl.core.model import Cell
from cellctl.core.monitoring.monitor import ElapsedMonitor, HumanMonitor
from cellctl.core.monitoring.oedtw import DEFAULT_RATE, OpenEndDTW
from cellctl.core.monitoring.remaining import METHODS, OperatorPace, remaining

MAX_BRIDGE_S = 1.0  # gaps longer than this are not interpolated (the operator may have moved)
STALE_S = 1.0  # no frame for this long: the stream is considered lost for the task in hand


class OEDTWMonitor:
    """HumanMonitor from OE-DTW progress on the wrist stream, one estimator per template."""

    def __init__(self, references: Mapping[str, ArrayLike], method: str = "rate", *,
                 rate: float = DEFAULT_RATE, max_bridge_s: float = MAX_BRIDGE_S,
                 stale_s: float = STALE_S, robust: bool = True) -> None:
        if method not in METHODS:
            raise ValueError(f"unknown remaining-time method {method!r} ({' | '.join(METHODS)})")
        self.method = method
        self.pace = OperatorPace()
        self.rate = rate
        self.max_bridge_s = max_bridge_s
        self.stale_s = stale_s
        self._est = {task: OpenEndDTW(ref, robust=robust, rate=rate)
                     for task, ref in references.items()}
        self._task: str | None = None
        self._t0: float | None = None
        self._last_t: float | None = None
        self._last_frame: np.ndarray | None = None
        self.bridged = 0  # frames interpolated over gaps, since construction
        self.skipped = 0  # frames known lost (a late first frame, long gaps), since construction

    @property
    def tasks(self) -> frozenset[str]:
        """Tasks that have a template."""
        return frozenset(self._est)

    @property
    def task(self) -> str | None:
        """The task the frames are going to."""
        return self._task

    def start(self, task: str, t: float | None = None) -> None:
        """The human has begun `task` at stream time `t`: a new query.

        Without `t` the task's start on the stream's clock is taken from its first frame (the
        stream's epoch need not be the cell clock's)."""
        self._task = task
        self._t0 = t
        self._last_t = None
        self._last_frame = None
        est = self._est.get(task)
        if est is not None:
            est.reset()

    def stop(self) -> None:
        """The human has finished the task in hand; frames are ignored until the next start."""
        self._task = None

    def feed(self, frame: ArrayLike, t: float | None = None) -> float | None:
        """Take one wrist frame (6 values) stamped `t`; return the progress, None without one."""
        est = self._est.get(self._task) if self._task is not None else None
        if est is None:
            return None
        q = np.asarray(frame, dtype=float).reshape(-1)
        finite = bool(np.isfinite(q).all())
        if t is not None:
            if self._t0 is None:
                self._t0 = t
            elif t < self._t0:
                return None  # a frame from before the task began
        skipped = 0
        if t is not None and self._last_t is not None and self._last_frame is not None:
            gap = t - self._last_t
            if gap <= 0:
                return est.progress  # out of order: the driver should have dropped it
            missing = int(round(gap * self.rate)) - 1
            if 0 < missing and gap <= self.max_bridge_s and finite:
                for k in range(1, missing + 1):
                    w = k / (missing + 1)
                    est.update((1.0 - w) * self._last_frame + w * q)
                self.bridged += missing
            elif missing > 0:  # too long to guess the motion: the template may have moved on
                skipped = missing
        elif t is not None and est.frames == 0 and self._t0 is not None:
            skipped = max(0, int(round((t - self._t0) * self.rate)))  # the stream joined late
        if skipped:
            self.skipped += skipped
        p = est.update(q, skipped)
        if finite:  # a frame the tracker did not have counts as missing
            self._last_frame = q
            if t is not None:
                self._last_t = t
        return p

    def progress(self, task: str, elapsed: float | None = None) -> float | None:
        """OE-DTW progress on `task` if it is the task in hand and the stream is alive."""
        if task != self._task:
            return None
        est = self._est.get(task)
        if est is None or est.frames == 0:
            return None
        if (elapsed is not None and self._t0 is not None and self._last_t is not None
                and self._t0 + elapsed - self._last_t > self.stale_s):
            return None
        return est.progress

    def remaining(self, task: str, nominal: float, elapsed: float) -> float:
        """HumanMonitor: seconds left on `task`; starts a new query if `task` is a new one."""
        if task != self._task:
            self.start(task)
        return remaining(self.method, progress=self.progress(task, elapsed), elapsed=elapsed,
                         nominal=nominal, pace=self.pace.value)

    def task_done(self, task: str, nominal: float, duration: float) -> None:
        """HumanMonitor: the operator's pace learns from each finished task."""
        self.pace.done(nominal, duration)


def monitor_from_config(cell: Cell, references: Mapping[str, ArrayLike] | None
                        ) -> HumanMonitor:
    """The monitor the cell file's [monitoring] asks for, falling back to elapsed time.

    `references` maps task names to loaded templates (the runtime reads
    them, the core does no I/O). Elapsed time answers when the method is `elapsed`, when there
    is no stream or no template at all; an OEDTWMonitor answers elapsed-time for any task it
    has no template for. `fallbacks` says why, for the runtime to log.
    """
    cfg = cell.monitoring
    refs = {t: r for t, r in (references or {}).items() if t in cell.tasks}
    if cfg.method != "oedtw" or not cfg.stream or not refs:
        return ElapsedMonitor()
    return OEDTWMonitor(refs, method=cfg.remaining)


def fallbacks(cell: Cell, references: Mapping[str, ArrayLike] | None) -> list[str]:
    """Why (part of) monitorH answers from elapsed time under this cell's [monitoring]."""
    cfg = cell.monitoring
    if cfg.method != "oedtw":
        return []
    if not cfg.stream:
        return ["monitoring.method = oedtw but no stream: elapsed-time fallback"]
    refs = {t for t in (references or {}) if t in cell.tasks}
    if not refs:
        return [f"monitoring.method = oedtw but no templates in {cfg.references}: "
                "elapsed-time fallback"]
    missing = [t.name for t in cell.tasks.values() if t.human.able and t.name not in refs]
    return ([f"tasks without a template use the elapsed-time fallback: {', '.join(missing)}"]
            if missing else [])
