"""An I/O thread dead for longer than the watchdog stops the watchdog pings (DESIGN §8,
Supervised I/O), so systemd restarts the service: the controller over the simulated buses
(sim-bus, sim-robot, sim-panel, each its own process), sd_notify to a real datagram socket
standing in for systemd with `WatchdogSec=1`, and `cellctl run`'s own per-scan hook. The robot
I/O thread is then stuck in a call that never returns, or ended: WATCHDOG=1 stops while the
scans go on; a stuck thread that comes back brings the pings back (so it was the cause)."""

from __future__ import annotations

import socket
import threading
import time
from pathlib import Path
from typing import Any

import pytest

from cellctl.core.cellfile import load_cell
from cellctl.runtime.service.controller import Controller
from cellctl.runtime.service.notify import Notifier, Watchdog
from cellctl.runtime.service.shift import status_hook
from cellctl.runtime.sim.buscell import simulators, wired_cell

PAPER = Path(__file__).resolve().parents[2] / "examples" / "paper_cell.toml"
pytestmark = [pytest.mark.timeout(180),  # the ended thread's SystemExit is the point
              pytest.mark.filterwarnings("ignore::pytest.PytestUnhandledThreadExceptionWarning")]


class _Systemd:
    """The notify socket's far end: every datagram with its arrival time."""

    def __init__(self, path: Path) -> None:
        self.path = str(path)
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self.sock.bind(self.path)
        self.sock.settimeout(0.1)
        self.got: list[tuple[float, str]] = []
        self._stop = threading.Event()
        self.t = threading.Thread(target=self._recv, daemon=True)
        self.t.start()

    def _recv(self) -> None:
        while not self._stop.is_set():
            try:
                msg = self.sock.recv(4096).decode()
            except OSError:
                continue
            for line in msg.splitlines():
                self.got.append((time.monotonic(), line))

    def pings(self, after: float = 0.0, before: float = float("inf")) -> list[float]:
        return [t for t, ln in list(self.got) if ln == "WATCHDOG=1" and after <= t < before]

    def close(self) -> None:
        self._stop.set()
        self.t.join(2)
        self.sock.close()


def _until(cond: Any, timeout: float) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.02)
    return False


@pytest.mark.parametrize("how", ["stuck", "ended"])
def test_dead_robot_io_stops_the_watchdog_pings(tmp_path: Path, how: str) -> None:
    systemd = _Systemd(tmp_path / "notify.sock")
    gate = threading.Event()
    try:
        with simulators(PAPER, None, 1.0, tmp_path) as ports:
            cell = wired_cell(load_cell(PAPER), ports)
            ctl = Controller(cell)
            notify = Notifier(environ={"NOTIFY_SOCKET": systemd.path,
                                       "WATCHDOG_USEC": "1000000"})
            assert notify.watchdog_interval_s == 1.0
            runner = threading.Thread(target=ctl.run, daemon=True)
            try:
                ctl.start(30.0, lambda *_: None)
                ctl.on_scan.append(status_hook(ctl, notify, Watchdog(notify)))
                runner.start()
                assert _until(lambda: len(systemd.pings()) >= 3, 20.0), systemd.got
                assert ctl.world.io_stalled(1.0) is None

                async def stuck() -> Any:  # a call that never returns, on the I/O thread
                    gate.wait(60.0)
                    return ctl.driver.state

                async def ended() -> Any:
                    raise SystemExit("robot I/O thread ends")  # not caught: the thread dies

                ctl.driver.scan = stuck if how == "stuck" else ended  # type: ignore[method-assign]
                killed = time.monotonic()
                if how == "ended":
                    assert _until(lambda: not ctl.poller.alive, 10.0)
                # past the limit (1 s) and one ping interval: silence while the scans go on
                assert _until(lambda: ctl.world.io_stalled(1.0) is not None, 10.0)
                assert "robot I/O silent" in str(ctl.world.io_stalled(1.0))
                quiet_from = max(killed, time.monotonic()) + 1.5
                scans = ctl.runner.stats.scans
                time.sleep(max(0.0, quiet_from - time.monotonic()) + 2.0)
                assert ctl.runner.stats.scans > scans + 20  # the scan loop is alive
                assert systemd.pings(after=quiet_from) == [], (how, killed, systemd.got[-5:])
                if how == "stuck":  # the thread comes back: the pings come back
                    ctl.driver.scan = type(ctl.driver).scan.__get__(ctl.driver)  # type: ignore[method-assign]
                    gate.set()
                    back = time.monotonic()
                    assert _until(lambda: systemd.pings(after=back), 15.0), systemd.got[-5:]
            finally:
                gate.set()
                ctl.runner.finished = True  # teardown: end the loop wherever the robot is
                runner.join(10.0)
                ctl.close()
    finally:
        systemd.close()
