"""The simulated operator's wrists: task templates and perturbed executions of them.

A template is what a recording of a task by a careful operator would look like: both wrists
moving smoothly (minimum-jerk segments) through via points, ~30 Hz. The via points are drawn
deterministically from the task name and a seed, so the templates written as the cell's
`references` and the executions streamed by the simulated panel operator come from the same
motion. An execution of a template is what a real operator does on the day: a different total
duration, speed changes and hesitations (time warping), standing a few centimetres elsewhere
(offset), via points moved by a few centimetres, sensor noise and dropped frames.

This module deliberately imports nothing from the controller's monitoring code: the simulator
must not agree with the estimator by sharing its bugs.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import numpy as np

from cellctl.core.model import Agent, Cell

FRAME_RATE = 30.0  # Hz, a Kinect-class skeleton tracker
HOME = np.array([[0.45, 0.22, 1.00], [0.45, -0.22, 1.00]])  # left, right wrist at rest (m)
# The box each wrist's via points are drawn from (around the table in front of the operator).
_BOX_LO = np.array([[0.25, 0.00, 0.85], [0.25, -0.55, 0.85]])
_BOX_HI = np.array([[0.75, 0.55, 1.30], [0.75, 0.00, 1.30]])
_SEGMENT_S = (1.0, 2.2)  # nominal seconds per via-to-via segment


def task_seed(task: str, seed: int = 0) -> int:
    """A stable seed per task name (Python's hash() is salted per process)."""
    h = hashlib.sha256(f"{task}:{seed}".encode()).digest()
    return int.from_bytes(h[:8], "little")


def _minimum_jerk(s: np.ndarray) -> np.ndarray:
    return s * s * s * (10.0 + s * (-15.0 + 6.0 * s))


@dataclass(frozen=True)
class Template:
    """One task's reference motion: per wrist, via points and the phases they are passed at."""

    task: str
    duration: float  # nominal seconds (the task's human time)
    vias: tuple[np.ndarray, np.ndarray]  # per wrist (K_w, 3), first and last = home
    knots: tuple[np.ndarray, np.ndarray]  # per wrist (K_w,), increasing phases 0 .. 1
    rests: int = 0  # moments at which both hands rest together (looking, thinking) ...
    rest: float = 0.0  # ... each taking this fraction of one of `rests` equal parts of the task

    def motion_phase(self, u: np.ndarray) -> np.ndarray:
        """Task time u in [0, 1] to the phase of the motion: flat while the hands rest."""
        u = np.clip(np.asarray(u, dtype=float), 0.0, 1.0)
        if self.rests <= 0 or self.rest <= 0:
            return u
        k = self.rests
        seg = np.minimum(np.floor(u * k), k - 1)
        r = np.clip((u * k - seg - self.rest / 2) / (1.0 - self.rest), 0.0, 1.0)
        return (seg + r) / k

    def position(self, phase: np.ndarray,
                 vias: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
        """Both wrists at the given phases in [0, 1], shape (n, 6); `vias` overrides the path."""
        phase = np.clip(np.asarray(phase, dtype=float), 0.0, 1.0)
        vias = self.vias if vias is None else vias
        out = np.empty((phase.size, 6))
        for w in range(2):
            kn, vp = self.knots[w], vias[w]
            k = np.clip(np.searchsorted(kn, phase, side="right") - 1, 0, len(kn) - 2)
            s = (phase - kn[k]) / (kn[k + 1] - kn[k])
            a = _minimum_jerk(np.clip(s, 0.0, 1.0))[:, None]
            out[:, 3 * w:3 * w + 3] = vp[k] + a * (vp[k + 1] - vp[k])
        return out

    def frames(self, rate: float = FRAME_RATE) -> np.ndarray:
        """The recorded reference: M = duration * rate frames of 6 values."""
        m = max(2, int(round(self.duration * rate)))
        return self.position(self.motion_phase(np.linspace(0.0, 1.0, m)))


def make_template(task: str, duration: float, seed: int = 0, rest: float = 0.0) -> Template:
    """The template of `task` lasting `duration` nominal seconds, deterministic per name/seed.

    `rest` in [0, 1): the hands rest together at one moment per ~2.5 s of task, for that
    fraction of it (assembly work: look, align, think) — stretches where progress is ambiguous
    from the wrists alone."""
    if not 0.0 <= rest < 1.0:
        raise ValueError(f"rest must be in [0, 1), got {rest}")
    if not duration > 0:
        raise ValueError(f"task {task}: duration must be > 0, got {duration}")
    rng = np.random.default_rng(task_seed(task, seed))
    vias, knots = [], []
    for w in range(2):
        n_seg = max(2, int(round(duration / rng.uniform(*_SEGMENT_S))))
        pts = [HOME[w]]
        for _ in range(n_seg - 1):
            pts.append(rng.uniform(_BOX_LO[w], _BOX_HI[w]))
        pts.append(HOME[w])
        weights = rng.uniform(0.6, 1.4, size=n_seg)
        kn = np.concatenate([[0.0], np.cumsum(weights) / weights.sum()])
        kn[-1] = 1.0
        vias.append(np.array(pts))
        knots.append(kn)
    return Template(task=task, duration=float(duration), vias=(vias[0], vias[1]),
                    knots=(knots[0], knots[1]), rests=max(1, int(round(duration / 2.5))),
                    rest=float(rest))


@dataclass(frozen=True)
class Perturbation:
    """How a day's execution differs from the template (all lengths in metres)."""

    offset: float = 0.05  # std of the operator's standing offset (x, y; z a third of it)
    via: float = 0.03  # std of each inner via point's displacement, per axis
    noise: float = 0.02  # sensor noise std per coordinate
    drop: float = 0.05  # probability of a single dropped frame
    bursts_per_min: float = 2.0  # dropout bursts (tracker lost the operator), 3..12 frames
    pauses_per_min: float = 4.0  # hesitations, 0.3..1.5 s each
    speed_var: float = 0.3  # relative amplitude of speed changes
    drift: float = 0.0  # relative amplitude of a pace drifting across the task (one slow swing)
    rate: float = FRAME_RATE

    @classmethod
    def none(cls) -> Perturbation:
        return cls(offset=0.0, via=0.0, noise=0.0, drop=0.0, bursts_per_min=0.0,
                   pauses_per_min=0.0, speed_var=0.0)


@dataclass(frozen=True)
class MotionTrace:
    """One simulated execution of a task at the wrist: frame times (s from the start), frames
    (n, 6), the true progress. (The scheduler's `Execution` is Alg. 1's state, not this.)

    True progress is the template's progress at that instant, (u + 1) / M with u the template
    frame index (fractional) the operator is at — the quantity OE-DTW estimates.
    """

    task: str
    duration: float
    times: np.ndarray
    frames: np.ndarray
    progress: np.ndarray
    m: int = 0  # template frames M the progress refers to

    def remaining(self) -> np.ndarray:
        """The true remaining time at each frame."""
        return np.maximum(0.0, self.duration - self.times)


def phase_profile(duration: float, rng: np.random.Generator, p: Perturbation,
                  dt: float = 0.01) -> tuple[np.ndarray, np.ndarray]:
    """A time warp: phase(t) from 0 to 1 over `duration`, with speed changes and pauses."""
    n = max(2, int(np.ceil(duration / dt)) + 1)
    t = np.linspace(0.0, duration, n)
    speed = np.ones(n)
    if p.speed_var > 0:
        # a few smooth speed changes: random sinusoids of periods 2..10 s
        for _ in range(3):
            period = rng.uniform(2.0, 10.0)
            speed += p.speed_var / 2 * np.sin(2 * np.pi * t / period + rng.uniform(0, 2 * np.pi))
        speed = np.maximum(speed, 0.3)
    if p.drift > 0:  # a pace that changes over the task (tiring, warming up): period 1.5 x
        speed *= 1.0 + p.drift * np.sin(2 * np.pi * t / (1.5 * duration)
                                         + rng.uniform(0, 2 * np.pi))
        speed = np.maximum(speed, 0.05)
    n_pauses = rng.poisson(p.pauses_per_min * duration / 60.0)
    for _ in range(n_pauses):
        start, length = rng.uniform(0.05, 0.9) * duration, rng.uniform(0.3, 1.5)
        speed[(t >= start) & (t < start + length)] = 0.0
    if speed.sum() <= 0:
        speed[:] = 1.0
    phase = np.concatenate([[0.0], np.cumsum((speed[1:] + speed[:-1]) / 2)])
    return t, phase / phase[-1]


def execute(template: Template, duration: float, seed: int = 0,
            perturbation: Perturbation | None = None) -> MotionTrace:
    """An execution of `template` lasting `duration` seconds, perturbed as a real one is."""
    p = perturbation or Perturbation()
    rng = np.random.default_rng(task_seed(template.task, 1_000_003 + seed))
    # frames at the stream's rate; the last one is the end of the task, as in the template
    n = max(2, int(round(duration * p.rate)))
    times = np.arange(n) / p.rate
    tt, ph = phase_profile(float(times[-1]), rng, p)
    phase = np.interp(times, tt, ph)
    vias = []
    for w in range(2):
        v = template.vias[w].copy()
        v[1:-1] += rng.normal(0.0, p.via, size=v[1:-1].shape)
        vias.append(v)
    frames = template.position(template.motion_phase(phase), (vias[0], vias[1]))
    off = rng.normal(0.0, p.offset, size=3) * np.array([1.0, 1.0, 1 / 3])
    frames += np.tile(off, 2)
    frames += rng.normal(0.0, p.noise, size=frames.shape)
    keep = rng.random(n) >= p.drop
    for _ in range(rng.poisson(p.bursts_per_min * duration / 60.0)):
        b = int(rng.integers(0, n))
        keep[b:b + int(rng.integers(3, 13))] = False
    keep[0] = True  # the tracker has the operator when the task starts
    m = template.frames(p.rate).shape[0]
    progress = (phase * (m - 1) + 1) / m
    return MotionTrace(task=template.task, duration=float(duration), times=times[keep],
                     frames=frames[keep], progress=progress[keep], m=m)


def cell_templates(cell: Cell, seed: int = 0) -> dict[str, Template]:
    """The template of every task the human is able to do, at its nominal human time."""
    return {t.name: make_template(t.name, t.time(Agent.HUMAN), seed)
            for t in cell.tasks.values() if t.human.able}


def cell_references(cell: Cell, seed: int = 0, rate: float = FRAME_RATE
                    ) -> dict[str, np.ndarray]:
    """The recorded references (`<task>.npy` contents) of the cell's human tasks."""
    return {name: tpl.frames(rate) for name, tpl in cell_templates(cell, seed).items()}
