"""`cellctl bench` part `scan`: the keys of DESIGN §9 (figures measured, not asserted).

What can be checked on any machine, loaded or not, is the loop's bookkeeping: one second of
10 ms deadlines is 101 of them (0, 10, ..., 1000 ms); each is either scanned or skipped by an
overrun (a scan more than a period late counts once and skips at least that deadline), and
a wake-up is never early.
"""

from __future__ import annotations

from cellctl.bench import PARTS
from cellctl.bench.scan import run

DEADLINES = 101  # 0 ms .. 1000 ms in 10 ms steps: the quick run's max_time_s = 1.0


def test_bench_scan_reports_the_design_keys() -> None:
    assert PARTS["scan"] == "cellctl.bench.scan"
    out = run(quick=True)
    assert out["period_ms"] == 10.0
    scans, overruns = out["scans"], out["overruns"]
    assert isinstance(overruns, int) and overruns >= 0 and scans >= 1
    if overruns == 0:
        assert scans == DEADLINES  # every deadline scanned
    else:
        assert scans + overruns <= DEADLINES  # each overrun skipped at least one deadline
    assert 0 <= out["jitter_median_ms"] <= out["jitter_p99_ms"] <= out["jitter_max_ms"]
    assert out["overruns"] == 0 or out["jitter_max_ms"] > out["period_ms"]  # why it overran
    assert isinstance(out["heartbeat_gap_max_ms"], float | int) and out["heartbeat_gap_max_ms"] > 0
    assert out["live"]["heartbeat_gap_max_ms"] == out["heartbeat_gap_max_ms"]
