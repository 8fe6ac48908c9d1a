"""DESIGN §6's `sim --json` shape, key by key: one check that the CLI tests and the scenario
tests share (a helper module, so no test module imports another)."""

from __future__ import annotations

# DESIGN §6, written out key by key. Extensions the code adds: a message's panel reply "code";
# "fault" on a job and on the shift when the shift ended in fault.
JOB_KEYS = {"job", "plan", "timeline", "messages", "makespan", "idle", "metrics"}
PLAN_KEYS = {"job", "status", "objective", "cycle_time", "levels", "metrics", "solver",
             "solve_time_s", "gap"}
LEVEL_KEYS = {"cycle_time", "human", "robot"}
PLAN_METRIC_KEYS = {"kind", "value", "bound"}
TIMELINE_KEYS = {"task", "agent", "level", "start", "end", "outcome"}
MESSAGE_KEYS = {"time", "source", "message", "task", "result", "reason"}
SHIFT_KEYS = {"makespan", "metrics"}


def _is_num(x) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool)


def check_sim_json(out: dict, metric_names: set[str]) -> None:
    """Every key of DESIGN §6's `sim --json`, no more (but the extensions), with its type."""
    faulted = "fault" in out["shift"]
    assert set(out) == {"jobs", "shift"}
    assert set(out["shift"]) == SHIFT_KEYS | ({"fault"} if faulted else set())
    assert _is_num(out["shift"]["makespan"]) and set(out["shift"]["metrics"]) == metric_names
    for j in out["jobs"]:
        assert set(j) - {"fault", "unfired"} == JOB_KEYS
        for u in j.get("unfired", []):  # scenario events that never fired (an extension)
            assert set(u) == {"source", "message", "task", "when", "reason"}
            assert u["reason"].startswith("never fired")
        p = j["plan"]
        assert set(p) - {"reason"} == PLAN_KEYS and p["job"] == j["job"]
        assert p["status"] in ("optimal", "feasible", "infeasible", "error")
        for lv in p["levels"]:
            assert set(lv) == LEVEL_KEYS
        for m in p["metrics"].values():
            assert set(m) == PLAN_METRIC_KEYS
        for e in j["timeline"]:
            assert set(e) == TIMELINE_KEYS
            assert e["agent"] in ("human", "robot")
            # DESIGN §6: "pause" is the plan's pause (task "pause", agent "human")
            assert e["outcome"] in ("done", "aborted", "failed", "home", "pause")
            assert (e["outcome"] == "pause") == (e["task"] == "pause")
            assert isinstance(e["level"], int) and e["level"] >= 1
            assert _is_num(e["start"]) and _is_num(e["end"])
        for m in j["messages"]:
            assert set(m) == MESSAGE_KEYS | {"code"}
            assert m["source"] in ("human", "robot") and isinstance(m["message"], str)
            assert m["result"] in ("accepted", "refused") and isinstance(m["reason"], str)
            assert _is_num(m["time"]) and isinstance(m["code"], int)
        assert _is_num(j["makespan"])
        assert set(j["idle"]) == {"human", "robot"} and all(map(_is_num, j["idle"].values()))
        assert set(j["metrics"]) == metric_names and all(map(_is_num, j["metrics"].values()))
