"""`cellctl run` on bad input: a one-line reason and exit 2, never a traceback, nothing written."""

from __future__ import annotations

import socket
import subprocess
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from wired import EXAMPLE, wired_cell_file  # noqa: E402

from cellctl.core.cellfile import load_cell  # noqa: E402
from cellctl.runtime.service.journal import Journal  # noqa: E402


def _run(cell: Path, *extra: str, timeout: float = 60) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "cellctl", "run", str(cell),
                           "--exit-after-shift", *extra],
                          capture_output=True, text=True, timeout=timeout)


def _one_line_exit2(p: subprocess.CompletedProcess, *words: str) -> str:
    assert p.returncode == 2, (p.returncode, p.stderr[-2000:])
    assert "Traceback" not in p.stderr
    errors = [ln for ln in p.stderr.splitlines() if ln.startswith("error: ")]
    assert len(errors) == 1, p.stderr
    for w in words:
        assert w in errors[0], errors[0]
    return errors[0]


@pytest.fixture
def dead_ports():
    """Ports nobody listens on (bound, not listening: a connect is refused), kept reserved."""
    socks = []
    for _ in range(3):
        s = socket.socket()
        s.bind(("127.0.0.1", 0))
        socks.append(s)
    ports = [s.getsockname()[1] for s in socks]
    yield {"modbus": ports[0], "dashboard": ports[1], "hub": ports[2], "node": 0x15}
    for s in socks:
        s.close()


def test_run_needs_the_hardware_sections(tmp_path: Path) -> None:
    p = _run(EXAMPLE)  # the paper's cell has [robot] and [panel], no [journal]
    _one_line_exit2(p, "[journal]")
    head = EXAMPLE.read_text().split("\n[robot]")[0]
    bare = tmp_path / "bare.toml"
    bare.write_text(head)
    _one_line_exit2(_run(bare), "[robot]", "[panel]", "[journal]")


def test_unreachable_robot_is_exit_2_with_the_reason(tmp_path: Path, dead_ports) -> None:
    journal = tmp_path / "j.sqlite"
    cell = wired_cell_file(tmp_path / "cell.toml", dead_ports, journal)
    p = _run(cell, "--startup-timeout", "1.5")
    _one_line_exit2(p, "Modbus reachable", "not connected")
    assert "waiting: Modbus reachable" in p.stderr  # said while it waited


def test_journal_of_another_cell_is_refused_and_kept(tmp_path: Path, dead_ports) -> None:
    journal = tmp_path / "j.sqlite"
    cell = wired_cell_file(tmp_path / "cell.toml", dead_ports, journal)
    other = tmp_path / "other.toml"
    other.write_text(cell.read_text().replace('name = "paper-cell"', 'name = "other-cell"'))
    j = Journal.open(journal, load_cell(other))
    j.new_shift()
    j.add({"kind": "shift_started", "t": 0.0})
    j.commit()
    j.close()
    before = journal.read_bytes()
    _one_line_exit2(_run(cell), "journal of another cell", "other-cell")
    assert journal.read_bytes() == before


@pytest.mark.parametrize("content", [b"this is not a database" * 50, b""],
                         ids=["corrupt", "empty-but-not-sqlite"])
def test_corrupt_journal_is_refused(tmp_path: Path, dead_ports, content: bytes) -> None:
    journal = tmp_path / "j.sqlite"
    journal.write_bytes(content or b"\x00" * 4096)
    cell = wired_cell_file(tmp_path / "cell.toml", dead_ports, journal)
    before = journal.read_bytes()
    _one_line_exit2(_run(cell), "not a cellctl journal")
    assert journal.read_bytes() == before


def test_newer_schema_and_locked_journal_are_refused(tmp_path: Path, dead_ports) -> None:
    import fcntl
    import sqlite3

    journal = tmp_path / "j.sqlite"
    cell = wired_cell_file(tmp_path / "cell.toml", dead_ports, journal)
    Journal.open(journal, load_cell(cell)).close()
    con = sqlite3.connect(journal)
    con.execute("UPDATE meta SET value = '99' WHERE key = 'schema'")
    con.commit()
    con.close()
    _one_line_exit2(_run(cell), "schema 99 is newer")
    journal2 = tmp_path / "j2.sqlite"
    cell2 = wired_cell_file(tmp_path / "cell2.toml", dead_ports, journal2)
    Journal.open(journal2, load_cell(cell2)).close()
    with journal2.open("rb") as f:
        fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)  # another cellctl run holds it
        _one_line_exit2(_run(cell2), "locked by another process")


@pytest.mark.parametrize(("section", "key", "value", "why"), [
    ("robot", "on_stop", "later", 'must be "finish" or "abort"'),
    ("robot", "autoplay", "yes", "must be true or false"),
    ("panel", "sdo_setup", 1, "must be true or false"),
])
def test_hardware_keys_are_validated_with_their_key_path(tmp_path: Path, section: str,
                                                         key: str, value: object,
                                                         why: str) -> None:
    import tomllib

    from cellctl.core.cellfile import CellFileError, parse_cell

    data = tomllib.loads(EXAMPLE.read_text())
    data[section][key] = value
    with pytest.raises(CellFileError) as e:
        parse_cell(data, "cell.toml")
    assert f"{section}.{key}: {why}" in str(e.value)


def test_a_failed_start_leaves_the_journal_as_it_was(tmp_path: Path, dead_ports) -> None:
    """A start whose checks fail writes no record: a complete shift stays the one the
    report shows, a new journal stays empty (the next start is no resume)."""
    journal = tmp_path / "j.sqlite"
    cell = wired_cell_file(tmp_path / "cell.toml", dead_ports, journal)
    _one_line_exit2(_run(cell, "--startup-timeout", "1", "--new-shift"), "Modbus reachable")
    from cellctl.runtime.service.journal import read_journal

    _, recs = read_journal(journal)
    assert recs == []
    p = _run(cell, "--startup-timeout", "1")
    assert "resuming" not in p.stderr


def test_sigterm_while_waiting_for_the_robot_stops_with_exit_0(tmp_path: Path,
                                                               dead_ports) -> None:
    """The unit waits for ever (`--startup-timeout 0`): `systemctl stop` then must not hang
    until its SIGKILL (DESIGN §8: SIGTERM ... exit 0); nothing was commanded."""
    import signal
    import threading

    cell = wired_cell_file(tmp_path / "cell.toml", dead_ports, tmp_path / "j.sqlite")
    p = subprocess.Popen([sys.executable, "-m", "cellctl", "run", str(cell),
                          "--startup-timeout", "0"], stderr=subprocess.PIPE, text=True)
    guard = threading.Timer(60, p.kill)  # a hang guard: the test's, not the controller's
    guard.start()
    try:
        for line in p.stderr:  # ends when the process does (the guard kills a hung one)
            if "waiting: Modbus reachable" in line:
                break
        p.send_signal(signal.SIGTERM)
        rest = p.communicate(timeout=30)[1]
        assert p.returncode == 0, rest[-2000:]
        assert "nothing started" in rest
    finally:
        guard.cancel()
        if p.poll() is None:
            p.kill()
            p.wait()
