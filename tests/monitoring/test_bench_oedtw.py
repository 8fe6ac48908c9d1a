"""`cellctl bench` part `oedtw`: the keys of DESIGN §9 (figures measured, not asserted)."""

from __future__ import annotations

from cellctl.bench import PARTS
from cellctl.bench.oedtw import run


def test_bench_part_reports_the_design_keys() -> None:
    assert PARTS["oedtw"] == "cellctl.bench.oedtw"
    out = run(quick=True)
    assert out["m"] == 900
    for key in ("update_us_median", "progress_mae", "remaining_mae_nominal",
                "remaining_mae_rate"):
        assert isinstance(out[key], float) and out[key] > 0
    assert out["progress_mae"] < out["progress_mae_plain"]
    # both estimators on the harder (assembly-like) family too, split early / late
    for est in ("nominal", "rate", "blend"):
        for part in ("", "_early", "_late"):
            key = f"remaining_mae_{est}_hard{part}"
            assert isinstance(out[key], float) and out[key] > 0, key
    assert 0 < out["progress_mae_assembly"] < out["progress_mae_plain"]
    # the floor: the real duration known leaves only progress errors and in-task pace changes
    for fam in ("", "_hard"):
        floor = out[f"remaining_mae_known_duration{fam}"]
        assert 0 < floor < out[f"remaining_mae_nominal{fam}"]
