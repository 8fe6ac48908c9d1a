"""sd_notify over a real AF_UNIX datagram socket standing in for systemd's (sd_notify(3)):
READY, STATUS, WATCHDOG received; the watchdog withheld while scans are late; the abstract
namespace; a no-op without NOTIFY_SOCKET; a dead or full socket never raises nor blocks."""

from __future__ import annotations

import logging
import os
import shutil
import socket
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path

import pytest
import structlog
from structlog.testing import capture_logs

from cellctl.runtime.service.notify import Notifier, Watchdog

ROOT = Path(__file__).resolve().parents[2]


class FakeClock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


@pytest.fixture
def sock_dir() -> Iterator[Path]:
    # short: sun_path holds 108 bytes, pytest's tmp_path can be longer
    d = Path(tempfile.mkdtemp(prefix="ntf"))
    yield d
    shutil.rmtree(d, ignore_errors=True)


@pytest.fixture
def systemd(sock_dir: Path) -> Iterator[tuple[socket.socket, str]]:
    """A bound datagram socket like the one systemd passes in NOTIFY_SOCKET."""
    s = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    path = str(sock_dir / "notify")
    s.bind(path)
    s.settimeout(5.0)
    yield s, path
    s.close()


@pytest.fixture
def info_logs() -> Iterator[None]:
    """Let info events through to capture_logs whatever level another test configured."""
    saved = structlog.get_config()
    structlog.configure(wrapper_class=structlog.make_filtering_bound_logger(logging.DEBUG))
    yield
    structlog.configure(**saved)


def received(s: socket.socket) -> list[str]:
    """Every datagram waiting on s, without waiting for more."""
    out = []
    s.setblocking(False)
    try:
        while True:
            out.append(s.recv(4096).decode())
    except BlockingIOError:
        pass
    finally:
        s.settimeout(5.0)
    return out


def test_ready_status_watchdog_stopping_reach_the_socket(systemd) -> None:
    s, path = systemd
    clock = FakeClock()
    n = Notifier({"NOTIFY_SOCKET": path, "WATCHDOG_USEC": "5000000"}, clock=clock)
    assert n.enabled and n.watchdog_interval_s == 5.0
    assert n.ready(status="buses up, journal open")
    assert s.recv(4096) == b"READY=1\nSTATUS=buses up, journal open"
    assert n.status("job J1 level 1")
    assert s.recv(4096) == b"STATUS=job J1 level 1"
    assert n.watchdog()
    assert s.recv(4096) == b"WATCHDOG=1"
    assert n.extend_timeout(2.5)
    assert s.recv(4096) == b"EXTEND_TIMEOUT_USEC=2500000"
    assert n.stopping(status="finishing T5, then home")
    assert s.recv(4096) == b"STOPPING=1\nSTATUS=finishing T5, then home"
    n.close()


def test_status_is_sent_only_when_it_changes_and_as_one_line(systemd) -> None:
    s, path = systemd
    n = Notifier({"NOTIFY_SOCKET": path})
    assert n.ready(status="waiting for the panel")
    assert not n.status("waiting for the panel")  # already shown
    assert n.status("fault: protective stop\nunlock on the pendant")
    assert not n.status("fault: protective stop unlock on the pendant")
    assert n.status("waiting for the panel")
    assert received(s) == ["READY=1\nSTATUS=waiting for the panel",
                           "STATUS=fault: protective stop unlock on the pendant",
                           "STATUS=waiting for the panel"]


def test_watchdog_is_rate_limited_to_half_the_interval(systemd) -> None:
    s, path = systemd
    clock = FakeClock()
    n = Notifier({"NOTIFY_SOCKET": path, "WATCHDOG_USEC": "2000000"}, clock=clock)
    sent_at = []
    for k in range(400):  # 4 s in 10 ms steps: pings at 0, 1, 2, 3 s (half of 2 s)
        clock.t = k / 100
        if n.watchdog():
            sent_at.append(clock.t)
    assert sent_at == [0.0, 1.0, 2.0, 3.0]
    assert received(s) == ["WATCHDOG=1"] * 4


def test_watchdog_is_off_without_usec_or_for_another_pid(systemd) -> None:
    s, path = systemd
    for env in ({"NOTIFY_SOCKET": path},
                {"NOTIFY_SOCKET": path, "WATCHDOG_USEC": "5000000",
                 "WATCHDOG_PID": str(os.getpid() + 1)},
                {"NOTIFY_SOCKET": path, "WATCHDOG_USEC": "0"},
                {"NOTIFY_SOCKET": path, "WATCHDOG_USEC": "five"}):
        n = Notifier(env)
        assert n.watchdog_interval_s is None, env
        assert not n.watchdog_due() and not n.watchdog(), env
    n = Notifier({"NOTIFY_SOCKET": path, "WATCHDOG_USEC": "3000000",
                  "WATCHDOG_PID": str(os.getpid())})
    assert n.watchdog_interval_s == 3.0 and n.watchdog()
    assert received(s) == ["WATCHDOG=1"]


def test_scan_watchdog_pings_only_while_scans_keep_their_deadlines(systemd) -> None:
    """Scans every 1/128 s (exact in binary), WatchdogSec=1s, 3 on-time scans needed after a
    late one. On time for scans 0-255: a ping at scan 0, then every 64 scans (0.5 s): 0, 64,
    128, 192. Late for scans 256-511: none (systemd would restart the service). On time again
    from 512: a ping at 514 (the third on time), then 578."""
    s, path = systemd
    clock = FakeClock()
    dog = Watchdog(Notifier({"NOTIFY_SOCKET": path, "WATCHDOG_USEC": "1000000"}, clock=clock))
    pings = []
    for k in range(600):
        clock.t = k / 128
        if dog.kick(healthy=not (256 <= k < 512)):
            pings.append(k)
    assert pings == [0, 64, 128, 192, 514, 578]
    assert received(s) == ["WATCHDOG=1"] * 6
    assert dog.withheld == 514 - 256 and dog.healthy  # due at every scan from 256 to 513


def test_a_stalled_scan_sends_no_ping(systemd, info_logs) -> None:
    """A scan that never returns never kicks; one late scan after it withholds the ping."""
    s, path = systemd
    clock = FakeClock()
    dog = Watchdog(Notifier({"NOTIFY_SOCKET": path, "WATCHDOG_USEC": "1000000"}, clock=clock),
                   on_time=1)
    assert dog.kick(True)
    clock.t = 3.0  # the scan thread was stuck for 3 s
    with capture_logs() as logs:
        assert not dog.kick(False)
        assert not dog.kick(False)
    assert [e["event"] for e in logs] == ["notify.watchdog_withheld"]  # once, not per scan
    assert received(s) == ["WATCHDOG=1"]
    with capture_logs() as logs:
        assert dog.kick(True)
    assert [e["event"] for e in logs] == ["notify.watchdog_resumed"]


def test_abstract_namespace_socket() -> None:
    name = f"cellctl-test-{os.getpid()}-{id(object())}"
    s = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    s.bind("\0" + name)
    s.settimeout(5.0)
    try:
        n = Notifier({"NOTIFY_SOCKET": "@" + name})
        assert n.ready() and n.status("running")
        assert s.recv(4096) == b"READY=1"
        assert s.recv(4096) == b"STATUS=running"
    finally:
        s.close()


def test_no_op_without_notify_socket(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("NOTIFY_SOCKET", raising=False)
    monkeypatch.setenv("WATCHDOG_USEC", "1000000")
    made: list[tuple] = []
    real_socket = socket.socket

    def counted(*args, **kwargs):
        made.append(args)
        return real_socket(*args, **kwargs)

    monkeypatch.setattr(socket, "socket", counted)
    for n in (Notifier(), Notifier({"NOTIFY_SOCKET": ""})):
        assert not n.enabled and n.watchdog_interval_s is None
        assert not any([n.ready("x"), n.status("y"), n.watchdog(), n.stopping(),
                        n.extend_timeout(1.0)])
        assert not Watchdog(n).kick(True)
        assert made == []  # not even a socket was made
        n.close()


def test_a_dead_socket_never_raises_and_is_logged_once(sock_dir: Path, info_logs) -> None:
    path = str(sock_dir / "gone")
    n = Notifier({"NOTIFY_SOCKET": path})
    with capture_logs() as logs:
        assert not n.ready()
        assert not n.status("a")
        assert not n.status("b")
    assert [e["event"] for e in logs] == ["notify.send_failed"]
    assert logs[0]["socket"] == path and "READY=1" == logs[0]["message"]
    s = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    s.bind(path)  # systemd is back
    try:
        with capture_logs() as logs:
            assert n.status("c")
        assert s.recv(4096) == b"STATUS=c"
        assert [e["event"] for e in logs] == ["notify.send_recovered"]
    finally:
        s.close()
        os.unlink(path)
    with capture_logs() as logs:  # a new outage is logged again
        assert not n.status("d")
    assert [e["event"] for e in logs] == ["notify.send_failed"]


def test_a_full_socket_drops_messages_and_never_blocks(systemd) -> None:
    """Nobody reads the socket: once its queue is full a send fails at once (the scan thread
    must never wait for systemd); pytest-timeout catches a blocking send."""
    s, path = systemd
    n = Notifier({"NOTIFY_SOCKET": path})
    results = [n.status(f"status {i}") for i in range(5000)]
    assert results[0] and not all(results)
    assert len(received(s)) == sum(results)


def test_the_process_environment_is_read_by_a_child(systemd) -> None:
    """As systemd starts it: NOTIFY_SOCKET and WATCHDOG_USEC in the environment, no arguments."""
    s, path = systemd
    code = ("from cellctl.runtime.service.notify import Notifier, Watchdog\n"
            "n = Notifier(); w = Watchdog(n, on_time=1)\n"
            "assert n.watchdog_interval_s == 4.0, n.watchdog_interval_s\n"
            "n.ready('up'); w.kick(True); n.stopping()\n")
    env = {**os.environ, "PYTHONPATH": str(ROOT), "NOTIFY_SOCKET": path,
           "WATCHDOG_USEC": "4000000"}
    env.pop("WATCHDOG_PID", None)
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 0, r.stderr
    assert received(s) == ["READY=1\nSTATUS=up", "WATCHDOG=1", "STOPPING=1"]
