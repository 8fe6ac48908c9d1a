"""`cellctl study CELL`: paired virtual-time shifts per policy, on every core (DESIGN §6).

Each shift index is run under every policy with the same seeded real times and events, on
the given cell and/or on a seeded random cell; the table, the JSON and the charts compare each
policy with plain level-by-level execution ("off") shift by shift, and against the bound the
shift's real durations allow. Exit 0 with a study, 2 on bad input.
"""

from __future__ import annotations

import signal
import sys
import time
from pathlib import Path

import click

from cellctl.commands.common import cell_or_exit, fail_input, json_errors, print_json
from cellctl.core.model import Cell
from cellctl.runtime.service.journal import JournalError
from cellctl.study.executor import ExecutorError, check_executor, run_units_on
from cellctl.study.families import FAMILIES
from cellctl.study.fits import Fit, fit_durations, fits_json, journal_samples
from cellctl.study.result import study_result, write_study
from cellctl.study.runner import (
    DEFAULT_POLICIES,
    KINDS,
    STUDY_SCAN_MS,
    check_families,
    default_jobs,
    parse_policy,
    units,
)
from cellctl.study.summary import table


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt(f"signal {signum}")


def _names(value: str, what: str) -> list[str]:
    names = [v.strip() for v in value.split(",") if v.strip()]
    if not names:
        fail_input(f"--{what} names nothing")
    return list(dict.fromkeys(names))


@click.command()
@click.argument("cell", type=click.Path(dir_okay=False))
@click.option("--shifts", type=int, default=20, show_default=True,
              help="Paired shifts per family and cell kind.")
@click.option("--family", "family", default=",".join(FAMILIES), show_default=True,
              help=f"Families of variation, comma-separated ({', '.join(FAMILIES)}).")
@click.option("--policies", default=",".join(DEFAULT_POLICIES), show_default=True,
              help="Policies, comma-separated: off|paper|scaled|ahead|fill, each optionally "
                   "+lookahead.")
@click.option("--cells", default=",".join(KINDS), show_default=True,
              help="cell: the given cell's shift; random: a seeded random cell per shift.")
@click.option("--scan-ms", type=float, default=STUDY_SCAN_MS, show_default=True,
              help="The scan period of the study's runs (0: the cell's own). The windowed "
                   "policies scan every period while the window is open, so this sets the "
                   "study's speed; events are handled at the next scan under every policy.")
@click.option("--jobs", type=int, default=None,
              help="Worker processes of --executor local (default: every core).")
@click.option("--executor", default="local", show_default=True,
              help="local (a process pool here) or dask://HOST:PORT (an existing Dask "
                   "distributed cluster; pip install cellctl[dask]).")
@click.option("--seed", type=int, default=0, show_default=True, help="The study's seed.")
@click.option("--durations-from", "journals", multiple=True,
              type=click.Path(dir_okay=False),
              help="A journal written by `cellctl run` of this cell (repeatable): the given "
                   "cell's task durations are drawn from lognormals fitted to its done tasks.")
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object on stdout.")
@click.option("--out", "out_dir", type=click.Path(file_okay=False),
              help="Write study.json, shifts.jsonl (every shift, its plans and runs) and "
                   "the charts here.")
def study(cell: str, shifts: int, family: str, policies: str, cells: str, jobs: int | None,
          seed: int, as_json: bool, out_dir: str | None, scan_ms: float,
          executor: str, journals: tuple[str, ...]) -> None:
    """Compare rescheduling policies on paired seeded shifts of CELL."""
    json_errors(as_json)
    c = cell_or_exit(cell)
    if not c.shift:
        fail_input(f"{cell}: shift.jobs is empty: nothing to study")
    fams = _names(family, "family")
    pols = _names(policies, "policies")
    kinds = _names(cells, "cells")
    try:
        check_families(fams)
        for p in pols:
            parse_policy(p)
        check_executor(executor)
    except ValueError as e:
        fail_input(str(e))
    if bad := [k for k in kinds if k not in KINDS]:
        fail_input(f"--cells: unknown {', '.join(bad)} (one of {', '.join(KINDS)})")
    if shifts < 1:
        fail_input(f"--shifts must be >= 1, got {shifts}")
    if scan_ms < 0:
        fail_input(f"--scan-ms must be >= 0, got {scan_ms}")
    if jobs is not None and jobs < 1:
        fail_input(f"--jobs must be >= 1, got {jobs}")
    if "off" not in pols:
        pols.insert(0, "off")  # the baseline of every comparison
    period = scan_ms if scan_ms > 0 else None
    fitted, samples, notes = _fits(c, journals)
    todo = units(kinds, shifts, seed, fams, pols, period,
                 tuple((f.task, f.agent, f.mu, f.sigma) for f in fitted))
    signal.signal(signal.SIGTERM, _interrupt)  # stop the workers too (run_units' pool)
    t0 = time.perf_counter()
    records = []
    show = sys.stderr.isatty()
    done = [0]

    def lines(n: int) -> None:  # no terminal: one line per paired shift index completed
        done[0] += n
        click.echo(f"study: {done[0]}/{len(todo)} shift indices done", err=True)

    with click.progressbar(length=len(todo), label="shifts", file=sys.stderr,
                           hidden=not show) as bar:
        tick = bar.update if show else lines
        try:
            for rec in run_units_on(executor, c, todo, jobs or default_jobs(),
                                    progress=tick):
                records.append(rec)
        except (OSError, ExecutorError) as e:  # no cluster there, Dask missing
            fail_input(str(e))
    durations = ({"journals": list(journals), "fits": fits_json(fitted, samples),
                  "notes": notes} if journals else None)
    result = study_result(c, records, seed=seed, shifts=shifts, families=fams, cells=kinds,
                          policies=pols, period=period, durations=durations,
                          t0=t0)
    if out_dir:
        write_study(Path(out_dir), c, result, records)
    if as_json:
        print_json(result)
    else:
        click.echo(table(result["groups"]))
        for v in result["target"]:
            click.echo(f"{v['policy']}: " + ("meets the §9 target on every group" if
                                             v["meets_target"] else
                                             f"misses the §9 target on {', '.join(v['misses'])}"))
        for f in result.get("durations", {}).get("fits", []):
            click.echo(f"fit {f['task']} by the {f['agent']}: lognormal mean {f['mean']:.3g} s "
                       f"(sigma {f['sigma']:.3g}) from {f['n']} samples, sample mean "
                       f"{f['sample_mean']:.3g} s")
        for n in result.get("durations", {}).get("notes", []):
            click.echo(f"note: {n}")
        click.echo(f"{len(records)} paired shifts in {result['elapsed_s']:g} s")


def _fits(cell: Cell, journals: tuple[str, ...]
          ) -> tuple[list[Fit], dict[tuple[str, str], list[float]], list[str]]:
    """The fits `--durations-from` asks for (none without journals); a bad journal: exit 2."""
    if not journals:
        return [], {}, []
    try:
        samples, skipped = journal_samples(cell, journals)
    except JournalError as e:
        fail_input(str(e))
    fitted, notes = fit_durations(cell, samples)
    return fitted, samples, skipped + notes


COMMANDS = [study]
