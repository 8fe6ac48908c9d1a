"""The panel's I/O off the scan thread (DESIGN §8, issue 8): the controller's heartbeat keeps
its period while the caller stalls, a transport whose `recv` spins is dropped and reopened, a
full transmit queue (nobody acknowledges) is reported once and is no reconnect loop, and the
controller-facing methods never wait on the bus.

The buses here are python-can's `virtual` interface and small in-process fakes of the two
failure modes (python-can's own error for a full SocketCAN queue; a closed socketcand hub).
"""

from __future__ import annotations

import dataclasses
import errno
import threading
import time
import uuid
from collections.abc import Callable
from pathlib import Path
from typing import Any

import can
import pytest

from cellctl.core.cellfile import load_cell
from drivers.panel import PanelDriver, PanelLost
from drivers.panel_can import CanPanel
from drivers.panel_link import is_tx_full


def wait_until(cond: Callable[[], bool], timeout: float = 30.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if cond():
            return True
        time.sleep(0.005)
    return cond()


class TxFullBus(can.BusABC):
    """A SocketCAN bus alone on the wire: every send fails as python-can reports ENOBUFS."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(channel="alone", **kwargs)
        self.sends = 0

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self.sends += 1
        raise can.CanOperationError("Failed to transmit: No buffer space available",
                                    errno.ENOBUFS)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        time.sleep(timeout or 0)
        return None, False


class SpinningBus(can.BusABC):
    """A socketcand client whose hub has closed: recv returns nothing at once, forever."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(channel="closed", **kwargs)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        raise BrokenPipeError(32, "Broken pipe")

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        return None, False  # BusABC.recv loops on this until its timeout: a busy spin


def test_heartbeat_keeps_its_period_while_the_caller_stalls() -> None:
    channel = f"hb-{uuid.uuid4().hex}"
    d = CanPanel(lambda: can.Bus(interface="virtual", channel=channel), (1,),
                    sdo_setup=False)
    peer = can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
    try:
        d.poll()
        assert wait_until(lambda: d.counters["opens"] == 1)
        while peer.recv(0.01) is not None:
            pass
        # the caller (the scan, a plan being solved) stalls for 2 s, holding a core
        stall_from = time.time()  # the virtual bus stamps messages with time.time()
        end = time.monotonic() + 2.0
        x = 0
        while time.monotonic() < end:
            x += 1
        stall_to = time.time()
        stamps = []
        while (m := peer.recv(0)) is not None:
            if m.arbitration_id == 0x701:
                assert bytes(m.data) == b"\x05"
                stamps.append(m.timestamp)
        # beats went out while the caller never polled: the heartbeat is on its own timer,
        # not the caller's (held by the stall there would be none in it). How regular they
        # were is bench's figure (`scan.heartbeat_gap_max_ms`, DESIGN §9's 250 ms): a loaded
        # test machine cannot promise it
        during = [s for s in stamps if stall_from < s < stall_to]
        assert len(during) >= 2, (stamps, stall_from, stall_to)
        assert d.status.heartbeat_gap_max_ms < (stall_to - stall_from) * 1000.0
    finally:
        d.close()
        peer.shutdown()


def test_full_transmit_queue_is_reported_once_not_a_reconnect_loop() -> None:
    buses: list[TxFullBus] = []

    def factory() -> TxFullBus:
        buses.append(TxFullBus())
        return buses[-1]

    d = CanPanel(factory, (1,), heartbeat_timeout_s=0.3, sdo_setup=False)
    try:
        d.poll()
        assert wait_until(lambda: d.counters["tx_full"] >= 8, timeout=30.0)  # ~1.6 s of beats
        events = d.poll()
        assert len(buses) == 1 and d.counters["opens"] == 1 and d.counters["reopens"] == 0
        assert d.counters["tx_full_reports"] == 1 and d.counters["send_errors"] == 0
        lost = [e for e in events if isinstance(e, PanelLost)]
        assert len(lost) == 1 and "transmit queue full" in lost[0].reason
        assert "no node acknowledges" in d.status.reason
    finally:
        d.close()
    assert is_tx_full(can.CanOperationError("Transmit buffer full"))
    assert not is_tx_full(BrokenPipeError(32, "Broken pipe"))


class _FullShareTime:
    """panel_link's view of `time` on an idle machine: a thread that runs, runs all of its
    wall time (thread_time = monotonic). On a loaded machine a spinning recv gets only its
    share of a core, and the driver's CPU-share test (SPIN_CPU_SHARE) cannot tell it from
    a blocked one: that is the driver's limit, not what this test is about."""

    def __getattr__(self, name: str) -> Any:
        return getattr(time, name)

    @staticmethod
    def thread_time() -> float:
        return time.monotonic()


def test_a_spinning_transport_is_dropped_and_reopened_with_backoff(
        monkeypatch: pytest.MonkeyPatch) -> None:
    import drivers.panel_link as panel_link

    monkeypatch.setattr(panel_link, "time", _FullShareTime())
    opened: list[float] = []

    def factory() -> can.BusABC:
        opened.append(time.monotonic())
        return SpinningBus()

    d = CanPanel(factory, (1,), heartbeat_timeout_s=0.5, sdo_setup=False)
    try:
        d.poll()
        assert wait_until(lambda: d.counters["spins"] >= 2, timeout=30.0)
        assert len(opened) >= 2
        gaps = [b - a for a, b in zip(opened, opened[1:], strict=False)]
        assert all(g >= 0.2 for g in gaps), gaps  # reopened after a back-off, not at once
        assert d.counters["internal_errors"] == 0
    finally:
        d.close()


def test_controller_side_never_waits_on_a_bus_that_will_not_open() -> None:
    release = threading.Event()

    def factory() -> can.BusABC:
        release.wait(120.0)  # a connect hanging until the test lets it fail
        raise can.CanInterfaceNotImplementedError("no such bus")

    d = CanPanel(factory, (1, 2), sdo_setup=False)
    calls_done = threading.Event()

    def scan() -> None:
        for _ in range(50):
            d.poll()
            d.show(1, level=1, job=1, robot_task=2)
            d.leds(red=1)
            _ = d.status, d.counters, d.online
        calls_done.set()

    try:
        t = threading.Thread(target=scan, daemon=True)
        t.start()
        t.join(timeout=60.0)  # a hang guard, shorter than the factory's hold
        assert calls_done.is_set()  # every call returned while the bus was still opening
        release.set()
        assert wait_until(lambda: d.counters["open_failures"] >= 1)
        assert "cannot open the CAN bus" in d.status.reason
    finally:
        release.set()
        d.close()


def test_sdo_setup_key_must_be_a_boolean() -> None:
    cell = load_cell(Path(__file__).resolve().parent / "data" / "fast_cell.toml")
    bad = dataclasses.replace(cell, panel=dict(cell.panel or {}, sdo_setup="no"))
    with pytest.raises(ValueError, match="panel.sdo_setup"):
        PanelDriver.from_cell(bad)
    off = PanelDriver.from_cell(dataclasses.replace(cell, panel=dict(cell.panel or {},
                                                                     sdo_setup=False)))
    assert off.sdo_setup is False and not off.reopen_when_silent  # a virtual bus
    off.close()


def test_a_socketcand_link_asks_python_can_for_tcp_tune_unless_the_cell_says_no(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """Over socketcand the link opens python-can's bus with `tcp_tune` (TCP_NODELAY): without
    it, Nagle's algorithm held a press frame back behind an unacknowledged one for 10-35 ms
    (`bench bus`). A `[panel] tcp_tune = false` is passed on as it is; other interfaces get
    no such key (python-can's socketcan would refuse it)."""
    import socket

    from drivers import panel_link

    seen: list[dict[str, Any]] = []
    monkeypatch.setattr(panel_link.can, "Bus", lambda **kw: seen.append(kw) or "bus")
    with socket.create_server(("127.0.0.1", 0)) as probe:
        port = probe.getsockname()[1]
        base = {"interface": "socketcand", "host": "127.0.0.1", "port": port, "channel": "can0"}
        assert panel_link.open_bus(base) == "bus"
        assert panel_link.open_bus(base | {"tcp_tune": False}) == "bus"
    panel_link.open_bus({"interface": "virtual", "channel": "x"})
    assert [kw.get("tcp_tune") for kw in seen] == [True, False, None]
