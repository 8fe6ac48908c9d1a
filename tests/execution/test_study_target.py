"""The default policy on the random/slow shifts that decided its target (DESIGN §9).

Seed 1's random/slow shifts 1 and 19 carry the largest gaps to the clairvoyant limit of that
family (31 s and 34 s): the operator's chain holds a robot task that waits on several of their
tasks while the plan has them do first one the robot never waits for. In the plan's orders
(going ahead, the robot's critical task first) the default closed 34 % of those two gaps;
ordering both agents' work by the list schedule (core/scheduler/reorder.py) closes more than
half, with neither shift longer than plain execution and no job over a bound.
"""

from __future__ import annotations

from cellctl.study import runner as study
from cellctl.study.summary import aggregate


def test_the_default_closes_half_the_limit_gap_where_the_operator_order_decides():
    todo = [study.Unit("random", i, 1, ("slow",), ("off", "fill+lookahead"), 50.0)
            for i in (1, 19)]
    records = list(study.run_units(None, todo, 1))
    g = aggregate(records, ["off", "fill+lookahead"])["random/slow"]
    s = g["policies"]["fill+lookahead"]
    assert s["closed_limit"] >= 0.5, s
    assert s["slower"] == 0 and s["faults"] == 0 and s["jobs_over_average"] == 0
    for r in records:  # the limit is below every run
        assert all(run["makespan"] >= r["limit"] - 1e-6 for run in r["runs"].values())
