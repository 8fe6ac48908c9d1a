"""The simulated robot's Dashboard server on the wire, as a real UR answers (DESIGN §7.1):
one reply per command line, whatever the line's length, and `load` only of a program the
robot has (the cell's `[robot] program`, else `cellctl.urp`), stopping the one that plays.
"""

from __future__ import annotations

import socket
import time
from pathlib import Path
from typing import Any

DATA = Path(__file__).resolve().parent / "data"
CELL = DATA / "fast_cell.toml"


class Dash:
    def __init__(self, port: int) -> None:
        self.s = socket.create_connection(("127.0.0.1", port), timeout=3)
        self.f = self.s.makefile("rb")
        self.greeting = self.f.readline()

    def send(self, data: bytes) -> None:
        self.s.sendall(data)

    def line(self) -> str:
        return self.f.readline().decode().strip()

    def ask(self, cmd: str) -> str:
        self.send(cmd.encode() + b"\n")
        return self.line()

    def nothing_more(self) -> bool:
        """No reply is pending: a probe's answer is the next line."""
        return self.ask("robotmode") == "Robotmode: RUNNING"

    def close(self) -> None:
        self.f.close()
        self.s.close()


def _sim(spawn: Any, cell: Path = CELL) -> Dash:
    p = spawn(["sim-robot", "--cell", str(cell), "--port", "0", "--dashboard-port", "0"])
    return Dash(p.info["dashboard_port"])


def _wait_state(d: Dash, want: str, timeout: float = 30.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if d.ask("programState") == want:
            return True
        time.sleep(0.02)
    return False


def test_an_overlong_line_gets_one_reply_and_later_replies_stay_in_step(spawn: Any) -> None:
    d = _sim(spawn)
    try:
        d.send(b"x" * 100_000 + b"\n")
        assert d.line() == "could not understand: line too long"
        assert d.ask("safetystatus") == "Safetystatus: NORMAL"
        assert d.ask("programState") == "PLAYING cellctl.urp"
        # an overlong line in pieces, then two commands in one write
        d.send(b"y" * 3000)
        time.sleep(0.05)
        d.send(b"y" * 3000 + b"\nsafetystatus\nget loaded program\n")
        assert d.line() == "could not understand: line too long"
        assert d.line() == "Safetystatus: NORMAL"
        assert d.line() == "Loaded program: cellctl.urp"
        assert d.nothing_more()
    finally:
        d.close()


def test_load_knows_only_the_cells_program_and_stops_the_one_playing(spawn: Any) -> None:
    d = _sim(spawn)
    try:
        assert d.ask("load x.urp") == "File not found: x.urp"
        assert d.ask("load /programs/other.urp") == "File not found: /programs/other.urp"
        assert d.ask("programState") == "PLAYING cellctl.urp"  # nothing changed
        assert d.ask("load /programs/cellctl.urp") == "Loading program: /programs/cellctl.urp"
        # programState names the program as it was loaded: here by its path
        assert _wait_state(d, "STOPPED /programs/cellctl.urp")
        assert d.ask("play") == "Starting program"
        assert _wait_state(d, "PLAYING /programs/cellctl.urp")
        assert d.nothing_more()
    finally:
        d.close()


def test_the_cells_robot_program_key_names_the_stored_program(spawn: Any,
                                                               tmp_path: Path) -> None:
    cell = tmp_path / "cell.toml"
    cell.write_text(CELL.read_text().replace('home_time = 0.3', 'home_time = 0.3\n'
                                             'program = "station.urp"'))
    d = _sim(spawn, cell)
    try:
        assert d.ask("programState") == "PLAYING station.urp"
        assert d.ask("load cellctl.urp") == "File not found: cellctl.urp"
        assert d.ask("load station.urp") == "Loading program: station.urp"
        assert _wait_state(d, "STOPPED station.urp")
    finally:
        d.close()
