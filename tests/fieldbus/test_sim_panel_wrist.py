"""`cellctl sim-panel` streams the simulated operator's wrists (DESIGN §6, §7.4) while it works,
to the cell's `[monitoring] stream` — and streams nothing when the cell names no stream.

The receiver is a plain UDP socket decoding the JSON itself; the controller is a plain
python-can socketcand client on the simulated bus.
"""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import can
import numpy as np
import pytest

from cellctl.commands.fieldbus import _wrist_hook, _wrist_sender
from cellctl.core.cellfile import load_cell
from cellctl.core.scenario import NOMINAL
from drivers.panel_codec import (
    Button,
    ButtonCommand,
    CellState,
    Display,
    Heartbeat,
    Nmt,
    NodeState,
    PanelCodec,
)

DATA = Path(__file__).resolve().parent / "data"
CELL = DATA / "fast_cell.toml"


def cell_with_stream(tmp_path: Path, url: str) -> Path:
    p = tmp_path / "cell_stream.toml"
    p.write_text(CELL.read_text() + f'\n[monitoring]\nstream = "{url}"\n')
    return p


def udp_receiver() -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    s.settimeout(0.05)
    return s


def datagrams(s: socket.socket, seconds: float) -> list[dict[str, Any]]:
    out = []
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        try:
            out.append(json.loads(s.recv(65536)))
        except TimeoutError:
            continue
    return out


def test_no_stream_configured_means_no_sender() -> None:
    cell = load_cell(CELL)
    assert cell.monitoring.stream is None
    assert _wrist_sender(cell, NOMINAL, 1.0) is None
    assert _wrist_hook(None) is None


def test_hook_streams_to_the_cells_stream(tmp_path: Path) -> None:
    rx = udp_receiver()
    try:
        cell = load_cell(cell_with_stream(tmp_path, f"udp://127.0.0.1:{rx.getsockname()[1]}"))
        sender = _wrist_sender(cell, NOMINAL, 2.0)
        assert sender is not None and sender.address == rx.getsockname()
        hook = _wrist_hook(sender)
        assert hook is not None
        try:
            ex = hook("T1", 10.0, 0.25)  # 0.25 wall seconds at speed 2: 0.5 cell seconds
            assert sender.wait(timeout=30)  # every frame sent, however late (a hang guard)
            got = datagrams(rx, 0.2)  # loopback UDP: what was sent is already queued
        finally:
            sender.close()
        assert all(set(d) == {"t", "left", "right"} and len(d["left"]) == len(d["right"]) == 3
                   for d in got)
        # one datagram per frame of the execution (dropped frames are not sent), stamped on
        # the operator's clock x speed (§7.4): t = (start + time into the task) * speed, the
        # frames 1/30 s of cell time apart
        assert 0.5 - 0.05 <= ex.times[-1] <= 0.5 and len(got) == len(ex.times) == sender.sent
        assert [d["t"] for d in got] == pytest.approx([10.0 * 2.0 + t for t in ex.times],
                                                      abs=1e-4)
        steps = np.diff(ex.times) * 30.0
        assert np.allclose(steps, np.round(steps), atol=1e-6) and steps.min() >= 1 - 1e-6
    finally:
        rx.close()


def test_bad_stream_url_is_refused_with_exit_2(tmp_path: Path) -> None:
    bad = cell_with_stream(tmp_path, "tcp://127.0.0.1:5600")
    r = subprocess.run([sys.executable, "-m", "cellctl", "sim-panel", "--cell", str(bad)],
                       capture_output=True, text=True, timeout=30)
    assert r.returncode == 2
    # refused by the cell file's validation (key path monitoring.stream) or, failing that,
    # by sim-panel itself ([monitoring] stream): either way it names the key and the scheme
    assert "monitoring.stream" in r.stderr or "[monitoring] stream" in r.stderr
    assert "udp://" in r.stderr and "Traceback" not in r.stderr


def test_operator_streams_while_it_works(hub: Any, spawn: Any, tmp_path: Path) -> None:
    rx = udp_receiver()
    port = hub.info["port"]
    bus = can.Bus(interface="socketcand", channel="can0", host="127.0.0.1", port=port)
    codec = PanelCodec(0x15)

    def send(frame: Any) -> None:
        arb, data = codec.encode(frame)
        bus.send(can.Message(arbitration_id=arb, data=data, is_extended_id=False))

    try:
        cell = cell_with_stream(tmp_path, f"udp://127.0.0.1:{rx.getsockname()[1]}")
        p = spawn(["sim-panel", "--cell", str(cell), "--speed", "1", "--interface",
                   "socketcand", "--host", "127.0.0.1", "--port", str(port),
                   "--channel", "can0"])
        assert p.info["wrist_stream"].startswith("udp://127.0.0.1:")
        assert datagrams(rx, 0.3) == []  # nothing while the operator waits
        done: Button | None = None
        got: list[dict[str, Any]] = []
        deadline = time.monotonic() + 60  # a hang guard: the operator answers in ~0.5 s
        next_beat = 0.0
        while done is None and time.monotonic() < deadline:
            if time.monotonic() >= next_beat:
                next_beat = time.monotonic() + 0.2
                send(Heartbeat(0x01, NodeState.OPERATIONAL))
                send(Nmt(0x01, 0x15))
                send(Display(1, 1, CellState.RUNNING, 1))  # T1: 0.5 s for the operator
            m = bus.recv(0.01)
            if m is not None:
                f = codec.decode(m.arbitration_id, m.data)
                if isinstance(f, Button) and f.command == ButtonCommand.DONE:
                    done = f
            got += _drain(rx)
        assert done is not None and done.task == 1
        got += datagrams(rx, 0.3)  # the last frames sent before DONE
        # ~30 frames/s over 0.5 s less the dropped ones; DONE ends the stream, and a starved
        # sender thread may have sent only some of them by then: at least one, in order
        assert got, "no wrist frame while the operator worked"
        assert all(set(d) == {"t", "left", "right"} for d in got)
        assert [d["t"] for d in got] == sorted(d["t"] for d in got)
    finally:
        bus.shutdown()
        rx.close()


def _drain(s: socket.socket) -> list[dict[str, Any]]:
    out = []
    s.setblocking(False)
    try:
        while True:
            out.append(json.loads(s.recv(65536)))
    except BlockingIOError:
        pass
    finally:
        s.settimeout(0.05)
    return out
