"""`cellctl bench` part `study` (DESIGN §9): the study's throughput, shifts per second per
core, on the local process pool and on a 2-worker Dask cluster on this machine, same units.

The same paired shift indices (random cells, the slow family, off and fill) run first on the
local pool of 2 processes, then on a `distributed.LocalCluster` of 2 worker processes (one
thread each, started before the clock runs, as an existing cluster would be). A "shift" is
one (family, shift index) record, every policy of it run. Dask missing: the Dask figure is
None with the reason.
"""

from __future__ import annotations

import time
from typing import Any

from cellctl.study import runner as study
from cellctl.study.executor import run_on_dask

WORKERS = 2


def _units(quick: bool) -> list[study.Unit]:
    return study.units(["random"], 4 if quick else 12, 7, ("slow",), ("off", "fill"), 50.0)


def _rate(n: int, elapsed: float) -> float:
    return round(n / elapsed / WORKERS, 4)


def run(quick: bool = False) -> dict[str, Any]:
    todo = _units(quick)
    t0 = time.perf_counter()
    local = list(study.run_units(None, todo, WORKERS))
    out: dict[str, Any] = {"shifts": len(local), "cores": WORKERS,
                           "shifts_per_s_per_core_local": _rate(len(local),
                                                                time.perf_counter() - t0),
                           "shifts_per_s_per_core_dask": None}
    try:
        from distributed import LocalCluster
    except ImportError:
        out["dask"] = "not installed (pip install cellctl[dask])"
        return out
    with LocalCluster(n_workers=WORKERS, threads_per_worker=1, processes=True,
                      host="127.0.0.1", dashboard_address=None) as cluster:
        t0 = time.perf_counter()
        remote = list(run_on_dask(None, todo, cluster.scheduler_address))
        out["shifts_per_s_per_core_dask"] = _rate(len(remote), time.perf_counter() - t0)
    key = lambda r: (r["kind"], r["family"], r["index"])  # noqa: E731
    out["same_records"] = ([r["runs"] for r in sorted(local, key=key)]
                           == [r["runs"] for r in sorted(remote, key=key)])
    return out
