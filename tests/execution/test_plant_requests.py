"""The plant's requests in the scan (DESIGN §8, §12), in virtual time: Hold pauses like a lost
panel, at the next level boundary, and only Release lets the job go on; EnqueueJobs extends a
running shift and is BadInvalidState on a complete one; each call is a message of the report
with "source": "opcua", the user, the method, its arguments and the result; the snapshot the
scan publishes follows the cell (MachineryItemState mapped from its state)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from cellctl.core.cellfile import load_cell
from cellctl.runtime.faces.cell_snapshot import SnapshotBoard
from cellctl.runtime.faces.publish import SnapshotPublisher
from cellctl.runtime.ports.plant import PlantDesk, PlantInbox, PlantRequest
from cellctl.runtime.sim.simulate import simulate
from statecharts.commands import TaskStarted

PAPER = Path(__file__).resolve().parents[2] / "examples" / "paper_cell.toml"


def _run(script: Any) -> tuple[Any, dict[str, list[Any]]]:
    """The paper's shift with `script(runner, inbox, seen)` hooked after every scan."""
    cell = load_cell(PAPER)
    inbox, board = PlantInbox(), SnapshotBoard()
    seen: dict[str, list[Any]] = {"answers": [], "states": [], "started": []}

    def attach(runner: Any) -> None:
        seen["runner"] = [runner]
        runner.inbox, runner.desk = inbox, PlantDesk(runner)
        SnapshotPublisher(runner, board)

        def observe(cmd: Any, level: int | None) -> None:
            if isinstance(cmd, TaskStarted):
                seen["started"].append((cmd.time, cmd.task, level))

        runner.trail.observers.append(observe)
        runner.before_output.append(lambda now: seen["states"].append(
            (now, board.latest.state, runner.cellchart.state)))
        runner.before_output.append(lambda now: script(runner, inbox, seen))

    def ask(method: str, *args: Any) -> PlantRequest:
        return PlantRequest(method, args, "mes",
                            reply=lambda s, r: seen["answers"].append((method, s, r)))

    seen["ask"] = [ask]  # type: ignore[list-item]
    run = simulate(cell, attach=attach)
    return run, seen


def test_hold_waits_for_the_level_boundary_and_release() -> None:
    step = {"n": 0}

    def script(runner: Any, inbox: PlantInbox, seen: dict) -> None:
        ask = seen["ask"][0]
        chart = runner.cellchart
        if step["n"] == 0 and seen["started"]:  # the first task is under way: hold
            inbox.put(ask("Hold", "material short"))
            step["n"] = 1
        elif step["n"] == 1 and chart.is_job_paused():
            seen["paused_at"] = runner.now  # held at the boundary: the plant lets it go
            inbox.put(ask("Release"))       # (virtual time: the next scan takes it)
            step["n"] = 2

    run, seen = _run(script)
    assert run.ok, run.result["shift"]
    assert [a[:2] for a in seen["answers"]] == [("Hold", "Good"), ("Release", "Good")]
    j1 = run.result["jobs"][0]
    level1 = [e for e in j1["timeline"] if e["level"] == 1 and e["outcome"] != "pause"]
    later = [e for e in j1["timeline"] if e["level"] == 2]
    t0 = run.result["jobs"][0]["timeline"][0]["start"]
    paused = seen["paused_at"] - t0
    # the level in hand ran to its end; nothing of the next started while held
    assert paused >= max(e["end"] for e in level1) - 1e-6
    assert min(e["start"] for e in later) > paused
    pause = [p for p in j1["pauses"] if p["why"] == "opcua"]
    assert pause and pause[0]["reason"] == "material short"
    calls = [m for m in j1["messages"] if m["source"] == "opcua"]
    assert [(m["user"], m["method"], m["arguments"], m["result"]) for m in calls] == [
        ("mes", "Hold", ["material short"], "accepted"), ("mes", "Release", [], "accepted")]
    held = [s for t, s, c in seen["states"] if c == "job_paused"]
    assert held and set(held) == {"NotExecuting"}
    assert any(s == "Executing" for _, s, _ in seen["states"])


def test_enqueue_extends_the_shift_and_is_refused_once_it_is_complete() -> None:
    done = {"asked": False}

    def script(runner: Any, inbox: PlantInbox, seen: dict) -> None:
        if not done["asked"] and seen["started"]:
            inbox.put(seen["ask"][0]("EnqueueJobs", ["J2", "J9"]))  # J9 is no job
            inbox.put(seen["ask"][0]("EnqueueJobs", ["J2"]))
            done["asked"] = True

    run, seen = _run(script)
    assert [j["job"] for j in run.result["jobs"]] == ["J1", "J2", "J2"]
    (m1, s1, r1), (m2, s2, _) = seen["answers"]
    assert (s1, s2) == ("BadInvalidArgument", "Good") and "'J9'" in r1
    # the shift is complete now: EnqueueJobs is BadInvalidState (use StartShift)
    runner = seen["runner"][0]
    assert runner.cellchart.is_ended()
    call = runner.desk.handle(PlantRequest("EnqueueJobs", (["J1"],), "mes"))
    assert call.status == "BadInvalidState" and "StartShift" in call.reason
