"""`cellctl study --executor dask://HOST:PORT` (DESIGN §6, §12): a real Dask cluster of worker
processes on loopback gives the same JSON as the local pool, and a worker killed mid-study
costs only its shifts, which run again elsewhere."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

distributed = pytest.importorskip("distributed")

from cellctl.study import runner as study  # noqa: E402
from cellctl.study.executor import check_executor, run_on_dask  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "examples" / "paper_cell.toml"
ARGS = ["--shifts", "2", "--family", "slow,delegate", "--cells", "cell", "--policies",
        "off,fill+lookahead", "--json"]


@pytest.fixture(scope="module")
def cluster():
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address=None) as c:
        yield c


def _study(*extra: str) -> dict:
    r = subprocess.run([sys.executable, "-m", "cellctl", "study", str(PAPER), *ARGS, *extra],
                       capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    assert "shift indices done" in r.stderr  # progress as shifts complete
    out = json.loads(r.stdout)
    out.pop("elapsed_s")
    return out


def test_a_dask_cluster_gives_the_same_json_as_local(cluster):
    address = cluster.scheduler_address.removeprefix("tcp://")
    assert _study("--executor", f"dask://{address}") == _study("--executor", "local",
                                                               "--jobs", "1")


def test_a_worker_killed_mid_study_costs_only_its_shifts(cluster, paper_cell):
    todo = study.units(["cell"], 4, 3, ("slow",), ("off", "fill+lookahead"), 50.0)
    with distributed.Client(cluster) as client:
        pids = sorted(client.run(os.getpid).values())
    killed: list[int] = []

    def kill_one(n: int) -> None:
        if not killed:  # the first unit is back: the other worker holds some of the rest
            killed.append(pids[0])
            os.kill(pids[0], signal.SIGKILL)

    got = list(run_on_dask(paper_cell, todo, cluster.scheduler_address, kill_one))
    assert killed
    local = list(study.run_units(paper_cell, todo, 1))
    key = lambda r: (r["kind"], r["family"], r["index"])  # noqa: E731
    assert [key(r) for r in sorted(got, key=key)] == [key(r) for r in sorted(local, key=key)]
    for a, b in zip(sorted(got, key=key), sorted(local, key=key), strict=True):
        assert a["runs"] == b["runs"] and a["limit"] == b["limit"]


@pytest.mark.parametrize("bad", ["dask://", "dask://host", "dask://h:0", "spark://h:1", ""])
def test_a_bad_executor_is_named(bad):
    with pytest.raises(ValueError, match="local or dask://HOST:PORT"):
        check_executor(bad)


def test_bench_study_warms_both_executors_and_counts_them_alike():
    """`cellctl bench --only study`: both executors run the same units on 2 warmed workers,
    taking turns; the figures come with their rounds, loads and CPU per shift (no timing is
    asserted: DESIGN §12)."""
    from cellctl.bench import study as bench

    out = bench.run(quick=True)
    assert out["shifts"] == 4 and out["cores"] == 2 and out["same_records"] is True
    assert [set(r) for r in out["rounds"]] == [{"load_1min", "local", "dask"}]
    assert out["shifts_per_s_per_core_local"] == out["rounds"][0]["local"] > 0
    assert out["shifts_per_s_per_core_dask"] == out["rounds"][0]["dask"] > 0
    assert out["cpu_s_per_shift_local"] > 0 and out["cpu_s_per_shift_dask"] > 0
    assert len(out["load_avg_before"]) == len(out["load_avg_after"]) == 3
