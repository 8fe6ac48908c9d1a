"""The plant's snapshot shows only what the journal holds (DESIGN §8: committed before it goes
out): the paper's shift in virtual time, every scan's records through the journal's writer
thread into a real SQLite file — with a slow disk, so commits trail the scans — and at every
publication on the board the counters it shows are checked against the records committed in
the file at that moment (read by a connection of its own, as `cellctl report` reads it).
Published at once (no journal), the same check sees the board run ahead of the file."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from cellctl.core.cellfile import load_cell
from cellctl.runtime.faces.cell_snapshot import SnapshotBoard
from cellctl.runtime.faces.publish import SnapshotPublisher
from cellctl.runtime.service.journal import Journal, read_journal
from cellctl.runtime.service.journal_writer import JournalWriter
from cellctl.runtime.service.record import to_record
from cellctl.runtime.sim.simulate import simulate

PAPER = Path(__file__).resolve().parents[2] / "examples" / "paper_cell.toml"


def _committed(path: Path) -> tuple[int, int]:
    _, recs = read_journal(path)
    tasks = sum(r["kind"] == "task_ended" and r.get("outcome") == "done" for r in recs)
    return tasks, sum(r["kind"] == "job_ended" for r in recs)


def _shift(tmp: Path, deferred: bool) -> dict[str, Any]:
    cell = load_cell(PAPER)
    path = tmp / f"journal-{deferred}.sqlite"
    cell = dataclasses.replace(cell, journal={"path": str(path), "min_free_mb": 0})
    journal = Journal.open(path, cell)
    journal.new_shift()
    journal.commit()
    writer = JournalWriter(journal, delay_s=0.003)  # a slow disk: commits trail the scans
    board = SnapshotBoard()
    seen: dict[str, Any] = {"ahead": [], "checked": 0, "last": (0, 0)}
    publish = board.publish

    def checked(snap: Any) -> None:  # at every change of the counters: the file has them
        shown = (snap.counters.tasks_done, snap.counters.jobs_done)
        if shown != seen["last"]:
            seen["checked"] += 1
            have = _committed(path)
            if shown[0] > have[0] or shown[1] > have[1]:
                seen["ahead"].append((shown, have))
            seen["last"] = shown
        publish(snap)
    board.publish = checked  # type: ignore[method-assign]

    def attach(runner: Any) -> None:
        buffer: list[dict[str, Any]] = []
        pub = SnapshotPublisher(runner, board, journal_reason=(lambda: writer.fault(2.0))
                                if deferred else None)

        def observe(cmd: Any, level: int | None) -> None:
            rec = to_record(cmd, level)
            if rec is not None:
                rec.setdefault("t", runner.now)
                buffer.append(rec)

        def emit(out: Any, answer: Any) -> None:  # as the controller's `_output`
            recs = buffer[:]
            buffer.clear()
            published = pub.take()

            def release() -> None:
                runner.world.write(out)
                answer()
                published()
            writer.submit(recs, release)
            writer.drain(10.0)  # virtual time: the simulated world is not shared
        runner.trail.observers.append(observe)
        runner.emit = emit

    try:
        simulate(cell, attach=attach)
    finally:
        writer.close(10.0)
        journal.close()
    seen["final"] = (board.latest.counters.tasks_done, board.latest.counters.jobs_done)
    seen["file"] = _committed(path)
    return seen


def test_the_board_never_shows_what_is_not_committed(tmp_path: Path) -> None:
    held = _shift(tmp_path, deferred=True)
    assert held["checked"] >= 10  # every task of the shift, both jobs
    assert held["ahead"] == []
    assert held["final"] == held["file"] and held["file"][1] == 2
    at_once = _shift(tmp_path, deferred=False)  # the check can fail: published pre-commit
    assert at_once["ahead"], "a board published before the commit was not caught"
