"""Real durations for the study (`cellctl study CELL --durations-from JOURNAL…`, DESIGN §12).

Every cell running cellctl journals its operators' real times: this reads the shifts of the
given journals with the report's own reader (journal.read_journal, record.Recorder), keeps the
done tasks of journals written for the same cell (same name and digest), and fits a lognormal
per task and agent from at least MIN_SAMPLES samples (zero spread: the point value). A task and
agent with fewer samples keep the study family's nominal model, with a note. The study then
draws those tasks' durations from the fits (study_families.shift_scenario).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cellctl.core.digest import cell_digest
from cellctl.core.model import AGENTS, Cell
from cellctl.runtime.service.journal import journal_shifts, read_journal
from cellctl.runtime.service.record import Recorder

MIN_SAMPLES = 5


@dataclass(frozen=True)
class Fit:
    """A lognormal over one task's durations by one agent: log-mean mu, log-sd sigma."""

    task: str
    agent: str
    mu: float
    sigma: float
    n: int

    @property
    def mean(self) -> float:
        return math.exp(self.mu + self.sigma * self.sigma / 2.0)


def journal_samples(cell: Cell, paths: Sequence[str | Path]
                    ) -> tuple[dict[tuple[str, str], list[float]], list[str]]:
    """The done tasks' real durations per (task, agent) in the journals of this cell, and a
    note for each journal skipped (another cell)."""
    digest = cell_digest(cell)
    samples: dict[tuple[str, str], list[float]] = {}
    notes: list[str] = []
    for path in paths:
        shifts = journal_shifts(path)
        for n in shifts:
            meta, records = read_journal(path, n)
            if (meta.cell_name, meta.cell_digest) != (cell.name, digest):
                notes.append(f"{path}: a journal of another cell ({meta.cell_name}, digest "
                             f"{meta.cell_digest}; this cell's is {digest}): skipped")
                break
            rec = Recorder(cell)
            for r in records:
                rec.apply(r)
            for j in rec.result(rec.last_t)["jobs"]:
                for e in j["timeline"]:
                    if e["outcome"] == "done" and e.get("end_known", True) \
                            and e["end"] > e["start"]:
                        samples.setdefault((e["task"], e["agent"]), []).append(
                            e["end"] - e["start"])
    return samples, notes


def fit_durations(cell: Cell, samples: dict[tuple[str, str], list[float]]
                  ) -> tuple[list[Fit], list[str]]:
    """A lognormal per (task, agent) with at least MIN_SAMPLES samples (maximum likelihood:
    the mean and sd of the logs); notes for those left at the nominal model."""
    fits, notes = [], []
    for (task, agent), xs in sorted(samples.items()):
        if len(xs) < MIN_SAMPLES:
            notes.append(f"{task} by the {agent}: {len(xs)} done sample(s), fewer than "
                         f"{MIN_SAMPLES}: the nominal model")
            continue
        logs = [math.log(x) for x in xs]
        mu = sum(logs) / len(logs)
        sd = math.sqrt(sum((v - mu) ** 2 for v in logs) / len(logs))
        fits.append(Fit(task, agent, mu, sd if sd > 1e-12 else 0.0, len(xs)))
    seen = set(samples)
    for name, t in cell.tasks.items():
        for a in AGENTS:
            if t.able(a) and (name, a.value) not in seen:
                notes.append(f"{name} by the {a.value}: no done sample: the nominal model")
    return fits, notes


def fits_json(fits: Sequence[Fit], samples: dict[tuple[str, str], list[float]]
              ) -> list[dict[str, Any]]:
    """The fits beside their samples, for the study's JSON and chart."""
    out = []
    for f in fits:
        xs = samples[(f.task, f.agent)]
        out.append({"task": f.task, "agent": f.agent, "n": f.n, "mu": round(f.mu, 6),
                    "sigma": round(f.sigma, 6), "mean": round(f.mean, 6),
                    "sample_mean": round(sum(xs) / len(xs), 6),
                    "samples": [round(x, 6) for x in xs]})
    return out
