"""Fixtures for the fieldbus tests: the fast test cell and simulator processes on loopback.

Every server a test starts is its own process (or its own in-process server) on 127.0.0.1,
stopped by the fixture that started it; nothing is left behind.
"""

from __future__ import annotations

import json
import os
import selectors
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from cellctl.core.cellfile import load_cell
from cellctl.core.model import Cell

DATA = Path(__file__).resolve().parent / "data"
FAST_CELL = DATA / "fast_cell.toml"


def cellctl_command() -> list[str]:
    """The `cellctl` console script next to the interpreter, else the module's main()."""
    script = Path(sys.executable).parent / "cellctl"
    if script.exists():
        return [str(script)]
    return [sys.executable, "-c", "from cellctl.cli import main; main()"]


class Proc:
    """A simulator process that printed its ready line."""

    def __init__(self, args: list[str], tmp: Path, timeout: float = 15.0) -> None:
        self.args = args
        self.stderr_path = tmp / f"stderr-{time.monotonic_ns()}.log"
        self._stderr = self.stderr_path.open("wb")
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        self.p = subprocess.Popen(cellctl_command() + ["--log-level", "info"] + args,
                                  stdout=subprocess.PIPE, stderr=self._stderr, env=env)
        self.info: dict[str, Any] = self._ready(timeout)

    def _ready(self, timeout: float) -> dict[str, Any]:
        assert self.p.stdout is not None
        sel = selectors.DefaultSelector()
        sel.register(self.p.stdout, selectors.EVENT_READ)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if sel.select(timeout=0.1):
                line = self.p.stdout.readline()
                if not line:
                    break
                try:
                    info = json.loads(line)
                except ValueError:
                    continue
                if info.get("ready"):
                    return info
            if self.p.poll() is not None:
                break
        self.stop()
        raise RuntimeError(f"{self.args} did not start:\n{self.stderr()}")

    def stderr(self) -> str:
        self._stderr.flush()
        return self.stderr_path.read_text(errors="replace")[-4000:]

    def kill(self) -> None:
        """SIGKILL: the process vanishes without cleaning up (a crash, a power cut)."""
        if self.p.poll() is None:
            self.p.kill()
            self.p.wait(5)

    def stop(self) -> None:
        if self.p.poll() is None:
            self.p.send_signal(signal.SIGTERM)
            try:
                self.p.wait(5)
            except subprocess.TimeoutExpired:
                self.p.kill()
                self.p.wait(5)
        if self.p.stdout is not None:
            self.p.stdout.close()
        self._stderr.close()


@pytest.fixture
def fast_cell() -> Cell:
    return load_cell(FAST_CELL)


@pytest.fixture
def spawn(tmp_path: Path) -> Iterator[Any]:
    """spawn(args) starts a `cellctl` simulator command; all are stopped after the test."""
    procs: list[Proc] = []

    def _spawn(args: list[str], timeout: float = 15.0) -> Proc:
        p = Proc(args, tmp_path, timeout)
        procs.append(p)
        return p

    yield _spawn
    for p in procs:
        p.stop()


@pytest.fixture
def hub(spawn: Any) -> Proc:
    """A sim-bus hub on a port the system chose (port 0; its ready line names the port)."""
    return spawn(["sim-bus", "--port", "0"])


def wait_until(cond: Any, timeout: float, step: float = 0.01) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if cond():
            return True
        time.sleep(step)
    return bool(cond())


@pytest.fixture
def wait() -> Any:
    """wait(cond, timeout): poll a condition (the tests' only way to wait)."""
    return wait_until


@pytest.fixture
def dead_port() -> Iterator[int]:
    """A loopback port nobody listens on and nobody else can take while the test runs: bound,
    not listening, so a connect is refused (no free-port guess that another process wins)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        yield int(s.getsockname()[1])


def vcan_unavailable() -> str | None:
    """None when kernel vcan0 can be used here, else why not (the skip reason)."""
    if not os.path.exists("/sys/class/net/vcan0"):
        return "kernel interface vcan0 does not exist on this machine (no vcan module/netns)"
    try:
        import can

        can.Bus(interface="socketcan", channel="vcan0").shutdown()
    except Exception as e:  # noqa: BLE001 - any failure means: not usable here
        return f"vcan0 exists but cannot be opened: {e}"
    return None


@pytest.fixture
def vcan0() -> dict[str, str]:
    """python-can options for kernel vcan0; skips the test, with the reason, where it is absent."""
    why = vcan_unavailable()
    if why:
        pytest.skip(why)
    return {"interface": "socketcan", "channel": "vcan0"}
