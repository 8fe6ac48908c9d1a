"""A journal that cannot be written at run time holds the cell, never crashes it (issue 20,
DESIGN §8, §12): the journal on a small tmpfs filled up mid-shift — the controller says
"journal cannot be written" (log, STATUS=), holds (nothing new starts, nothing unjournaled goes
out), retries every second, and once space is back the shift goes on and completes with every
task once and no robot program twice. Needs root (mount); skipped elsewhere."""

from __future__ import annotations

import contextlib
import errno
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from cellrun import (  # noqa: E402
    EXAMPLES,
    check_no_program_twice,
    check_shift,
    finish,
    start_run,
    wait_journal,
)
from wired import wired_cell_file  # noqa: E402

from cellctl.runtime.sim.buscell import simulators  # noqa: E402

SPEED = 20.0
pytestmark = pytest.mark.timeout(400)


@pytest.fixture
def small_disk(tmp_path: Path):
    mnt = tmp_path / "disk"
    mnt.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=16m", "tmpfs", str(mnt)],
                       capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {r.stderr.strip()}")
    try:
        yield mnt
    finally:
        subprocess.run(["umount", "-l", str(mnt)], capture_output=True)


def _fill(mnt: Path) -> Path:
    """Fill the disk to the last byte. Unbuffered: a buffered writer keeps what did not fit and
    raises ENOSPC again when it is closed (it did on CI); the disk may also be full already."""
    filler = mnt / "filler"
    try:
        fd = os.open(filler, os.O_WRONLY | os.O_CREAT | os.O_APPEND)
    except OSError as e:
        if e.errno != errno.ENOSPC:
            raise
        return filler
    try:
        while True:
            os.write(fd, b"\0" * 65536)
    except OSError as e:
        if e.errno != errno.ENOSPC:
            raise
    finally:
        os.close(fd)
    return filler


def test_a_full_disk_holds_the_cell_and_the_shift_goes_on(tmp_path: Path,
                                                          small_disk: Path) -> None:
    robot_log = tmp_path / "robot-runs.jsonl"
    log = tmp_path / "run.log"
    with simulators(EXAMPLES / "paper_cell.toml", None, SPEED, tmp_path,
                    robot_args=("--log", str(robot_log))) as ports:
        journal = small_disk / "journal.sqlite"
        cell = wired_cell_file(tmp_path / "cell.toml", ports, journal)
        cell.write_text(cell.read_text() + "min_free_mb = 1\n")
        p = start_run(cell, SPEED, log, "--json")
        try:
            wait_journal(journal, lambda rs: any(r["kind"] == "task_ended" for r in rs),
                         proc=p)
            filler = _fill(small_disk)
            end = time.monotonic() + 60
            while "journal cannot be written" not in log.read_text(errors="replace"):
                assert p.poll() is None, log.read_text()[-3000:]
                assert time.monotonic() < end, "the full disk was never noticed"
                # a commit may still fit in the WAL: fill what a checkpoint freed
                with contextlib.suppress(OSError), (small_disk / "more").open("ab") as f:
                    f.write(b"\0" * 65536)
                time.sleep(0.05)
            time.sleep(2.0)  # held for a while: retried every second, never crashed
            assert p.poll() is None, log.read_text()[-3000:]
            filler.unlink(missing_ok=True)
            with contextlib.suppress(FileNotFoundError):
                (small_disk / "more").unlink()
            rc, out = finish(p)
        finally:
            if p.poll() is None:
                p.kill()
    text = log.read_text(errors="replace")
    assert rc == 0, text[-3000:]
    assert "holding the cell" in text and "journal written again" in text
    result = json.loads(out)
    check_shift(result, cell)
    check_no_program_twice(robot_log, cell)
    assert os.path.exists(journal)
