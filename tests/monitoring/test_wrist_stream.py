"""The wrist stream driver over a real loopback UDP socket, and the simulated sender into it."""

from __future__ import annotations

import json
import socket
import time
from collections.abc import Iterator

import numpy as np
import pytest

from cellctl.monitoring import OEDTWMonitor
from drivers.wrist_stream import MalformedFrame, WristStream, parse_frame, parse_url
from sim_bus.human_motion import make_template
from sim_bus.motion_sender import WristSender


def frame(t: float, left: list[float] | None = None, right: list[float] | None = None) -> bytes:
    return json.dumps({"t": t, "left": left or [0.4, 0.2, 1.0],
                       "right": right or [0.4, -0.2, 1.0]}).encode()


@pytest.fixture
def tx() -> Iterator[socket.socket]:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    yield s
    s.close()


def wait_received(stream: WristStream, n: int, timeout: float = 30.0) -> None:
    """Wait (a hang guard) until the receiver thread has read n datagrams."""
    end = time.monotonic() + timeout
    while stream.counters.received < n and time.monotonic() < end:
        time.sleep(0.005)
    assert stream.counters.received >= n


def test_bad_datagrams_dropped_and_counted(tx: socket.socket) -> None:
    with WristStream("127.0.0.1", 0, max_age_s=5.0) as rx:
        bad = [b"not json", b"[1, 2, 3]", b'{"t": 1.0, "left": [0, 0, 0]}',
               b'{"t": 1.0, "left": [0, 0], "right": [0, 0, 0]}',
               b'{"t": NaN, "left": [0, 0, 0], "right": [0, 0, 0]}',
               b'{"t": true, "left": [0, 0, 0], "right": [0, 0, 0]}',
               b'{"t": 1.0, "left": [0, "a", 0], "right": [0, 0, 0]}', b"\xff\xfe"]
        good = [frame(1.0), frame(2.0), frame(1.5), frame(2.0), frame(3.0, [1, 2, 3]),
                frame(2.9)]
        for d in bad[:4] + good[:3] + bad[4:] + good[3:]:
            tx.sendto(d, rx.address)
        wait_received(rx, len(bad) + len(good))
        out = rx.poll()
        assert [f.t for f in out] == [1.0, 2.0, 3.0]
        np.testing.assert_array_equal(out[2].values, [1, 2, 3, 0.4, -0.2, 1.0])
        c = rx.counters
        assert (c.malformed, c.out_of_order, c.accepted) == (len(bad), 3, 3)
        assert rx.poll() == []  # nothing new: returns at once


def test_stale_frames_dropped(tx: socket.socket) -> None:
    now = {"t": 50.0}
    # max age 1 s: a fresh frame outlives any plausible stall of this test between its send
    # and its poll (the queue's age is the receiver's monotonic clock: only lower bounds here)
    with WristStream("127.0.0.1", 0, max_age_s=1.0, clock=lambda: now["t"]) as rx:
        tx.sendto(frame(48.0), rx.address)  # two seconds old in the sender's time base
        tx.sendto(frame(49.95), rx.address)
        wait_received(rx, 2)
        assert [f.t for f in rx.poll()] == [49.95]
        assert rx.counters.stale == 1
        tx.sendto(frame(50.0), rx.address)
        wait_received(rx, 3)
        time.sleep(1.1)  # the scan loop fell behind: it waited in the queue too long
        assert rx.poll() == []
        assert rx.counters.stale == 2


def test_queue_is_bounded(tx: socket.socket) -> None:
    with WristStream("127.0.0.1", 0, capacity=5, max_age_s=5.0) as rx:
        for k in range(20):
            tx.sendto(frame(float(k)), rx.address)
        wait_received(rx, 20)
        assert rx.pending() == 5
        assert [f.t for f in rx.poll()] == [15.0, 16.0, 17.0, 18.0, 19.0]
        assert rx.counters.overflow == 15


def test_restarted_sender_accepted(tx: socket.socket) -> None:
    with WristStream("127.0.0.1", 0, max_age_s=5.0, restart_s=5.0) as rx:
        for t in (100.0, 101.0, 0.5, 0.6):
            tx.sendto(frame(t), rx.address)
        wait_received(rx, 4)
        assert [f.t for f in rx.poll()] == [100.0, 101.0, 0.5, 0.6]
        assert rx.counters.restarts == 1


def test_parsing_helpers() -> None:
    assert parse_url("udp://127.0.0.1:5601") == ("127.0.0.1", 5601)
    with pytest.raises(ValueError):
        parse_url("tcp://127.0.0.1:5601")
    f = parse_frame(b'{"t": 2, "left": [1, 2, 3], "right": [4, 5, 6], "seq": 9}')
    assert f.t == 2.0 and f.right == (4.0, 5.0, 6.0)
    with pytest.raises(MalformedFrame):
        parse_frame(b'{"t": 2, "left": [1, 2, 3], "right": [4, 5, Infinity]}')


def test_simulated_operator_streams_into_the_monitor() -> None:
    """sim_bus sender -> loopback UDP -> driver -> OE-DTW monitor, at 10x real time."""
    tpl = make_template("T5", 10.0)
    mon = OEDTWMonitor({"T5": tpl.frames()})
    # max_age_s: a frame may wait in the queue as long as a loaded machine keeps the poll
    # away (losing frames to staleness is test_stale_frames_dropped's, on its own clock)
    with WristStream("127.0.0.1", 0, max_age_s=30.0) as rx, \
            WristSender({"T5": tpl}, port=rx.address[1], speed=10.0) as tx:
        mon.start("T5")  # the stream's epoch is learnt from its first frame
        ex = tx.on_work("T5", 10.0, 1.2)  # 1.2 wall s at 10x: 12 s of work
        seen: list[float] = []
        end = time.monotonic() + 60.0  # a hang guard: the execution takes 1.2 s
        while time.monotonic() < end:
            for f in rx.poll():
                mon.feed(f.values, f.t)
                seen.append(f.t)
            if not tx.busy() and rx.pending() == 0 and len(seen) >= tx.sent:
                break
            time.sleep(0.01)  # the scan period
        assert tx.sent == len(ex.times)
        assert len(seen) == tx.sent  # nothing lost on loopback
        assert ex.duration == pytest.approx(12.0)
        assert seen == sorted(seen) and seen[0] == pytest.approx(100.0)  # 10 s x 10
        assert rx.counters.out_of_order == rx.counters.malformed == 0
        assert np.diff(seen).min() >= 1 / 30 - 1e-3  # cell-time spacing
        assert mon.progress("T5", 12.0) == pytest.approx(1.0, abs=0.03)
        assert mon.progress("T5", 14.0) is None  # 2 s of cell time without a frame: lost


def test_new_work_ends_the_execution_in_progress() -> None:
    tpl = make_template("T5", 10.0)
    with WristStream("127.0.0.1", 0) as rx, \
            WristSender({"T5": tpl}, port=rx.address[1], speed=1.0) as tx:
        tx.on_work("T5", 0.0, 10.0)
        time.sleep(0.2)
        tx.on_work("T1", 0.2, 1.0)  # a task with no template: one is made for it
        assert tx.wait(timeout=60.0)  # a hang guard: T1 streams for 1 s
        assert "T1" in tx.templates
        assert tx.sent < 100  # the first execution (300 frames) was cut short
