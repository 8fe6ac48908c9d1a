"""`cellctl bench` part `study` (DESIGN §9): the study's throughput, shifts per second per
core, on the local process pool and on a 2-worker Dask cluster on this machine, same units.

The same paired shift indices (random cells, the slow family, off and fill) run on a local
pool of 2 processes and on a `distributed.LocalCluster` of 2 worker processes (one thread
each). Both are started and warmed before the clock runs (modules imported, CBC loaded, the
plan cache empty), as an existing cluster would be: a cold start measures imports, not
shifts. The two executors take turns, `REPS` rounds, so a load that comes and goes on a shared
machine falls on both; each figure is the best round's (the least disturbed), and every
round's figures, the load averages and each executor's CPU seconds per shift (the worker
threads' own time, which the load barely moves) are reported beside them. A "shift" is one
(family, shift index) record, every policy of it run. Dask missing: the Dask figure is None
with the reason.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import time
from collections.abc import Sequence
from typing import Any

from cellctl.core.model import Cell
from cellctl.study import runner as study

WORKERS = 2
REPS = 3


def _units(quick: bool) -> list[study.Unit]:
    return study.units(["random"], 4 if quick else 12, 7, ("slow",), ("off", "fill"), 50.0)


def warm_worker(cell: Cell | None = None) -> int:
    """A worker made ready before the clock: the study's modules imported, CBC loaded, the
    plan cache empty (so every round plans its cells as the first did)."""
    from cellctl.core.assignment.formulation import load_solver

    study.set_cell(cell)
    load_solver("cbc")
    study.clear_plans()
    return os.getpid()


def timed_unit(unit: study.Unit) -> tuple[list[dict[str, Any]], float]:
    """A unit's records and the CPU seconds its thread spent on them."""
    c0 = time.thread_time()
    recs = study.run_unit(unit)
    return recs, time.thread_time() - c0


def timed_dask_unit(cell: Cell | None, unit: study.Unit) -> tuple[list[dict[str, Any]], float]:
    study.set_cell(cell)
    return timed_unit(unit)


def _rate(n: int, elapsed: float) -> float:
    return round(n / elapsed / WORKERS, 4)


def _local_round(todo: Sequence[study.Unit]) -> tuple[list[dict[str, Any]], float, float]:
    ctx = mp.get_context("spawn")
    with ctx.Pool(WORKERS, initializer=warm_worker) as pool:
        pool.map(_ready, range(2 * WORKERS), chunksize=1)  # every worker up and warm
        t0 = time.perf_counter()
        out = list(pool.imap_unordered(timed_unit, todo))
        elapsed = time.perf_counter() - t0
    return [r for recs, _ in out for r in recs], elapsed, sum(c for _, c in out)


def _dask_round(client: Any, todo: Sequence[study.Unit]
                ) -> tuple[list[dict[str, Any]], float, float]:
    from distributed import as_completed

    client.run(warm_worker)
    t0 = time.perf_counter()
    futures = [client.submit(timed_dask_unit, None, u, pure=False) for u in todo]
    out = [f.result() for f in as_completed(futures)]
    elapsed = time.perf_counter() - t0
    return [r for recs, _ in out for r in recs], elapsed, sum(c for _, c in out)


def _ready(_: int) -> int:
    time.sleep(0.2)  # long enough that each worker takes one
    return os.getpid()


def run(quick: bool = False) -> dict[str, Any]:
    todo = _units(quick)
    reps = 1 if quick else REPS
    load0 = os.getloadavg()
    rounds: list[dict[str, Any]] = []
    local: list[dict[str, Any]] = []
    remote: list[dict[str, Any]] = []
    best = {"local": 0.0, "dask": 0.0}
    cpu: dict[str, list[float]] = {"local": [], "dask": []}
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        have_dask = False
    else:
        have_dask = True
    cluster = client = None
    if have_dask:
        cluster = LocalCluster(n_workers=WORKERS, threads_per_worker=1, processes=True,
                               host="127.0.0.1", dashboard_address=None)
        client = Client(cluster)
    try:
        for _ in range(reps):
            row: dict[str, Any] = {"load_1min": round(os.getloadavg()[0], 2)}
            local, elapsed, c = _local_round(todo)
            row["local"] = _rate(len(local), elapsed)
            best["local"] = max(best["local"], row["local"])
            cpu["local"].append(c / max(len(local), 1))
            if client is not None:
                remote, elapsed, c = _dask_round(client, todo)
                row["dask"] = _rate(len(remote), elapsed)
                best["dask"] = max(best["dask"], row["dask"])
                cpu["dask"].append(c / max(len(remote), 1))
            rounds.append(row)
    finally:
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()
    out: dict[str, Any] = {
        "shifts": len(local), "cores": WORKERS, "rounds": rounds,
        "shifts_per_s_per_core_local": best["local"],
        "shifts_per_s_per_core_dask": best["dask"] if client is not None else None,
        "cpu_s_per_shift_local": round(min(cpu["local"]), 4),
        "cpu_s_per_shift_dask": round(min(cpu["dask"]), 4) if cpu["dask"] else None,
        "load_avg_before": [round(x, 2) for x in load0],
        "load_avg_after": [round(x, 2) for x in os.getloadavg()]}
    if client is None:
        out["dask"] = "not installed (pip install cellctl[dask])"
        return out
    key = lambda r: (r["kind"], r["family"], r["index"])  # noqa: E731
    out["same_records"] = ([r["runs"] for r in sorted(local, key=key)]
                           == [r["runs"] for r in sorted(remote, key=key)])
    return out
