"""Supervised I/O (issue 20, DESIGN §8): hostile peers over real sockets never end the
controller's I/O threads — a short Modbus reply, STATUS = 9, garbage PDUs, Dashboard lines
over 64 KiB or in binary, wrist datagrams with 400-digit numbers — each is a fault of that
peer the controller names, and the thread goes on once the peer behaves again."""

from __future__ import annotations

import json
import socket
import struct
import sys
import time
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

sys.path.insert(0, str(Path(__file__).resolve().parent))
from hostile import HostileDashboard, HostileModbus  # noqa: E402

from cellctl.runtime.ports.robot_poller import RobotPoller  # noqa: E402
from drivers.robot_modbus import ModbusRobot  # noqa: E402
from drivers.wrist_stream import WristStream  # noqa: E402

FUZZ = settings(max_examples=8, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.function_scoped_fixture,
                                       HealthCheck.too_slow])


def _until(cond, timeout: float = 8.0) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.01)
    return False


@pytest.fixture(scope="module")
def modbus_peer():
    server = HostileModbus()
    poller = RobotPoller(ModbusRobot("127.0.0.1", server.port, dashboard_port=None,
                                     timeout=0.2))
    poller.start()
    assert _until(lambda: poller.state.connected and poller.state.ok), poller.state
    yield server, poller
    poller.stop()
    server.close()


def _pdu(count: int, regs: list[int]) -> bytes:
    return bytes([3, 2 * count]) + struct.pack(f">{count}H", *regs)


HOSTILE_MODBUS = st.one_of(
    st.builds(lambda k: ("short", k), st.integers(1, 3)),
    st.builds(lambda v: ("status", v), st.integers(5, 0xFFFF)),
    st.builds(lambda b: ("bytes", b), st.binary(min_size=1, max_size=40)),
    st.builds(lambda c: ("exception", c), st.integers(1, 11)),
)


@FUZZ
@given(HOSTILE_MODBUS)
def test_hostile_modbus_replies_never_end_the_poller(modbus_peer, case) -> None:
    server, poller = modbus_peer
    kind, x = case

    def mutate(addr: int, count: int, regs: list[int]) -> bytes | None:
        if addr != 128:
            return None  # the handshake block, read every scan
        if kind == "short":
            return _pdu(max(0, count - x), regs[:max(0, count - x)])
        if kind == "status":
            return _pdu(count, regs[:5] + [x] + regs[6:])
        if kind == "bytes":
            return x
        return bytes([0x83, x])

    before = server.hostile_replies
    faults: list[str] = []

    def faulted() -> bool:
        _, events = poller.take()
        faults.extend(getattr(e, "reason", "") for e in events)
        said = " ".join(faults) + " ".join(poller.state.faults)
        if kind in ("short", "status"):  # a reconnect's "not connected" may come first
            return server.hostile_replies > before and "malformed reply" in said
        return server.hostile_replies > before and bool(said.strip())

    server.mutate = mutate
    try:
        assert _until(faulted), (case, poller.state)
    finally:
        server.mutate = None
    assert poller.alive, case
    said = " ".join(faults) + " ".join(poller.state.faults)
    if kind in ("short", "status"):
        assert "malformed reply" in said, (case, said)
    assert _until(lambda: poller.state.connected and poller.state.ok), (case, poller.state)


@pytest.fixture(scope="module")
def dashboard_peer():
    modbus, dash = HostileModbus(), HostileDashboard()
    poller = RobotPoller(ModbusRobot("127.0.0.1", modbus.port, dashboard_port=dash.port,
                                     timeout=0.3, program="cellctl.urp"))
    poller.start()
    assert _until(lambda: poller.state.ok, 10), poller.state
    yield dash, poller
    poller.stop()
    modbus.close()
    dash.close()


HOSTILE_LINES = st.one_of(
    st.just(b"P" * 70_000 + b"\n"),  # over StreamReader's 64 KiB limit
    st.binary(min_size=1, max_size=60).map(lambda b: b.replace(b"\n", b"") + b"\n"),
    st.sampled_from([b"\n", b"PLAYING\n", b"STOPPED other.urp\n", b"\xff\xfe\n",
                     b"Safetystatus: \x00\n"]),
)


@settings(FUZZ, max_examples=4)  # each waits for the supervisor's next round (~2 s)
@given(HOSTILE_LINES)
def test_hostile_dashboard_lines_never_end_the_supervisor(dashboard_peer, line) -> None:
    dash, poller = dashboard_peer
    before = dash.hostile_replies
    dash.reply = lambda cmd: line if cmd == "programState" else None
    try:
        assert _until(lambda: dash.hostile_replies > before and not poller.state.ok), (
            line[:40], poller.state)
    finally:
        dash.reply = None
    assert poller.alive
    assert any("Dashboard" in f or "program" in f for f in poller.state.faults), \
        poller.state.faults
    assert _until(lambda: poller.state.ok, 10), (line[:40], poller.state)


@pytest.fixture(scope="module")
def wrist_peer():
    stream = WristStream("127.0.0.1", 0, max_age_s=30)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    yield stream, tx
    tx.close()
    stream.close()


BIG = "7" * 400
HOSTILE_DATAGRAMS = st.one_of(
    st.binary(min_size=0, max_size=200),
    st.sampled_from([
        f'{{"t": {BIG}, "left": [0, 0, 0], "right": [0, 0, 0]}}',
        f'{{"t": 1, "left": [{BIG}, 0, 0], "right": [0, 0, 0]}}',
        '{"t": 1e999, "left": [0, 0, 0], "right": [0, 0, 0]}',
        '{"t": NaN, "left": [0, 0, 0], "right": [0, 0, 0]}',
        "[" * 50_000 + "]" * 50_000,
        '{"t": 1, "left": "x", "right": [0, 0, 0]}',
    ]).map(str.encode),
)


@FUZZ
@given(st.lists(HOSTILE_DATAGRAMS, min_size=1, max_size=4))
def test_hostile_wrist_datagrams_never_end_the_receiver(wrist_peer, datagrams) -> None:
    stream, tx = wrist_peer
    addr = stream.address
    bad_before = stream.counters.malformed
    for d in datagrams:
        tx.sendto(d[:60_000], addr)
    t = time.time() + 1000.0 + stream.counters.received  # after every frame so far
    good = json.dumps({"t": t, "left": [0.1, 0.2, 0.3], "right": [0.4, 0.5, 0.6]})
    got: list = []

    def arrived() -> bool:
        got.extend(stream.poll())
        return any(f.t == t for f in got)

    tx.sendto(good.encode(), addr)
    assert _until(arrived, 5), (datagrams, stream.counters)
    assert stream.alive
    assert stream.counters.malformed > bad_before or all(
        _valid(d) for d in datagrams)
    if stream.counters.malformed > bad_before:
        assert stream.last_malformed


def _valid(d: bytes) -> bool:
    try:
        obj = json.loads(d)
        return isinstance(obj, dict) and {"t", "left", "right"} <= set(obj)
    except ValueError:
        return False
