"""Where the study's shifts run (DESIGN §6, §12): `local` (a process pool on this machine) or
`dask://HOST:PORT` (an existing Dask distributed cluster, when one machine is not enough).

A unit (one paired shift index) is a pure function of the cell, its seed and its policies (the
study plans with a node limit, study_plan.py), so the same units give the same records on
either executor. On Dask each unit is one task; a worker lost mid-study costs only the units it
held, which the scheduler runs again on another worker. Dask is an optional extra
(`pip install cellctl[dask]`).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from typing import Any

from cellctl.core.model import Cell
from cellctl.study import runner as study

LOCAL = "local"
DASK = "dask://"
CONNECT_TIMEOUT_S = 10.0


class ExecutorError(RuntimeError):
    """The executor cannot run the study (Dask missing); the command says so, exit 2."""


def check_executor(value: str) -> str:
    """`local` or `dask://HOST:PORT`; anything else is a clear error (ValueError)."""
    if value == LOCAL:
        return value
    if value.startswith(DASK):
        host, sep, port = value[len(DASK):].rpartition(":")
        if host and sep and port.isdigit() and 1 <= int(port) <= 65535:
            return value
    raise ValueError(f"--executor {value!r}: local or dask://HOST:PORT")


def run_dask_unit(cell: Cell | None, unit: study.Unit) -> list[dict[str, Any]]:
    """One unit on a Dask worker: the given cell is the worker's (as the pool's initializer
    sets it), then the unit runs as it would locally."""
    study.set_cell(cell)
    return study.run_unit(unit)


def run_on_dask(cell: Cell | None, todo: Sequence[study.Unit], address: str,
                progress: Callable[[int], None] | None = None) -> Iterator[dict[str, Any]]:
    """The units on the cluster at `address` (tcp://HOST:PORT); records as units complete."""
    try:
        from distributed import Client, as_completed
    except ImportError as e:  # the optional extra is not installed
        raise ExecutorError("--executor dask://… needs Dask: pip install cellctl[dask]") from e
    with Client(address, timeout=CONNECT_TIMEOUT_S) as client:
        scattered = client.scatter(cell, broadcast=True) if cell is not None else None
        futures = [client.submit(run_dask_unit, scattered, u, pure=False) for u in todo]
        try:
            for fut in as_completed(futures):
                yield from fut.result()
                if progress:
                    progress(1)
        finally:
            client.cancel(futures)


def run_units_on(executor: str, cell: Cell | None, todo: Sequence[study.Unit], jobs: int,
                 progress: Callable[[int], None] | None = None) -> Iterator[dict[str, Any]]:
    """The units on the executor `check_executor` accepted (`jobs`: local processes)."""
    if executor == LOCAL:
        return study.run_units(cell, todo, jobs, progress)
    return run_on_dask(cell, todo, "tcp://" + executor[len(DASK):], progress)
