"""Journal faults are states, not crashes (issue 20), on real SQLite files through the CLI: a
damaged page refused at open (exit 2, which the unit's RestartPreventExitStatus=2 does not
restart), too little free space refused, a creation cut half-way not refused for ever, old
shifts moved to an archive that `cellctl report` reads, `report --shift N`."""

from __future__ import annotations

import json
import socket
import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from wired import wired_cell_file  # noqa: E402

from cellctl.core.cellfile import load_cell  # noqa: E402
from cellctl.runtime.service.journal import Journal, read_journal  # noqa: E402


@pytest.fixture
def dead_ports():
    socks = []
    for _ in range(3):
        s = socket.socket()
        s.bind(("127.0.0.1", 0))
        socks.append(s)
    yield {"modbus": socks[0].getsockname()[1], "dashboard": socks[1].getsockname()[1],
           "hub": socks[2].getsockname()[1], "node": 0x15}
    for s in socks:
        s.close()


def _cli(*args: str, timeout: float = 60) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "cellctl", *args], capture_output=True,
                          text=True, timeout=timeout)


def _fill(cell_file: Path, shifts: int, per_shift: int = 50) -> Path:
    """A journal with `shifts` complete shifts of `per_shift` records each."""
    cell = load_cell(cell_file)
    j = Journal.open(Path(str(cell.journal["path"])), cell)
    for _ in range(shifts):
        k = j.new_shift()
        j.add({"kind": "shift_started", "t": 0.0, "cell": cell.name,
               "cell_path": str(cell_file)})
        for i in range(per_shift):
            j.add({"kind": "robot_fault", "t": float(i), "fault": "stop",
                   "reason": f"shift {k} filler {i} " + "x" * 200})
        j.add({"kind": "shift_ended", "t": float(per_shift), "state": {}})
        j.commit()
    path = j.path
    j.close()
    return path


def _damage(path: Path) -> None:
    """Overwrite the middle of a b-tree page: the file still opens, COUNT(*) may pass."""
    con = sqlite3.connect(path)
    page = con.execute("PRAGMA page_size").fetchone()[0]
    con.execute("PRAGMA wal_checkpoint(TRUNCATE)")
    con.close()
    data = bytearray(path.read_bytes())
    npages = len(data) // page
    assert npages > 4
    k = npages // 2
    data[k * page + 8: k * page + 200] = bytes(range(192))
    path.write_bytes(bytes(data))


def test_a_damaged_page_is_refused_by_report_and_run(tmp_path: Path, dead_ports) -> None:
    journal = tmp_path / "j.sqlite"
    cell = wired_cell_file(tmp_path / "cell.toml", dead_ports, journal,
                           extra_robot="")
    _fill(cell, 3)
    _damage(journal)
    before = journal.read_bytes()
    r = _cli("report", str(journal), "--json")
    assert r.returncode == 2, (r.returncode, r.stdout[-500:], r.stderr[-2000:])
    assert "damaged journal" in r.stderr and "Traceback" not in r.stderr
    assert json.loads(r.stdout)["status"] == "error"
    r = _cli("run", str(cell), "--new-shift", "--exit-after-shift", "--startup-timeout", "2")
    assert r.returncode == 2, (r.returncode, r.stderr[-2000:])
    assert "damaged journal" in r.stderr and "Traceback" not in r.stderr
    assert journal.read_bytes() == before  # nothing written


def test_too_little_free_space_is_refused(tmp_path: Path, dead_ports) -> None:
    journal = tmp_path / "j.sqlite"
    cell = wired_cell_file(tmp_path / "cell.toml", dead_ports, journal)
    cell.write_text(cell.read_text() + "min_free_mb = 1e12\n")  # a petabyte: never free
    r = _cli("run", str(cell), "--exit-after-shift", "--startup-timeout", "2")
    assert r.returncode == 2, r.stderr[-2000:]
    assert "min_free_mb" in r.stderr and "Traceback" not in r.stderr
    assert not journal.exists() or journal.stat().st_size == 0


_CUT = """
import os, sqlite3, sys
from cellctl.core.cellfile import load_cell
from cellctl.runtime.service.journal import Journal

class Cut(sqlite3.Connection):
    def executemany(self, sql, rows):
        if "meta" in sql:
            os._exit(9)  # killed between the tables and their meta rows
        return super().executemany(sql, rows)

real = sqlite3.connect
sqlite3.connect = lambda *a, **k: real(*a, factory=Cut, **k)
Journal.open(sys.argv[2], load_cell(sys.argv[1]))
"""


def test_a_creation_cut_half_way_is_made_again(tmp_path: Path, dead_ports) -> None:
    """A process killed while it creates the journal leaves a file the next start makes
    again (one transaction), not one refused for ever as "meta incomplete"."""
    journal = tmp_path / "j.sqlite"
    cell_file = wired_cell_file(tmp_path / "cell.toml", dead_ports, journal)
    r = subprocess.run([sys.executable, "-c", _CUT, str(cell_file), str(journal)],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 9, r.stderr[-2000:]
    assert journal.exists()
    cell = load_cell(cell_file)
    j = Journal.open(journal, cell)
    assert j.meta.cell_name == cell.name
    j.close()
    con = sqlite3.connect(journal)
    assert dict(con.execute("SELECT key, value FROM meta"))["cell_name"] == cell.name
    con.close()


def test_old_shifts_go_to_an_archive_that_report_reads(tmp_path: Path, dead_ports) -> None:
    journal = tmp_path / "j.sqlite"
    cell = wired_cell_file(tmp_path / "cell.toml", dead_ports, journal)
    cell.write_text(cell.read_text() + "min_free_mb = 0\nkeep_shifts = 3\n")
    _fill(cell, 5)
    con = sqlite3.connect(journal)
    live = [r[0] for r in con.execute("SELECT DISTINCT shift FROM records ORDER BY shift")]
    con.close()
    assert live == [3, 4, 5]
    archives = sorted(tmp_path.glob("j-*.sqlite"))
    # DESIGN §12: <journal stem>-<first shift>-<last shift>.sqlite beside it
    assert archives == [tmp_path / "j-1-1.sqlite", tmp_path / "j-2-2.sqlite"]
    for k, arch in ((1, archives[0]), (2, archives[1])):
        _, recs = read_journal(arch)
        assert recs and all(f"shift {k} filler" in r["reason"] for r in recs
                            if r["kind"] == "robot_fault")
        r = _cli("report", str(arch), "--json")
        assert r.returncode == 0, r.stderr[-2000:]
        assert json.loads(r.stdout)["journal"]["records"] == 52
    r = _cli("report", str(journal), "--shift", "4", "--json")
    assert r.returncode == 0, r.stderr[-2000:]
    assert json.loads(r.stdout)["journal"]["shift"] == 4
    r = _cli("report", str(journal), "--shift", "1", "--json")
    assert r.returncode == 2 and "no shift 1" in r.stderr, r.stderr
