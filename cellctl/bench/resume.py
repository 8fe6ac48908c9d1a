"""The soak's `resume_s`: `cellctl run` restarted on a long shift's journal (DESIGN §9).

What a crash costs the cell is the whole restart, not only the journal's part: a fresh
`cellctl run` process (interpreter, imports), the journal opened with its integrity check and
folded, the I/O threads and the planning worker started, the start-up checks (Modbus and the
resumed robot command reconciled, the robot program PLAYING, the panel's heartbeat) passed
against the simulated buses (sim-bus, sim-robot, sim-panel, each its own process), up to the
first scan of the resumed shift. The times are read where systemd reads them: the service's
sd_notify datagrams on a socket of the bench's own (READY=1; the STATUS= the first scan sends).
The process is then killed as a crash would kill it (its process group: the worker too).
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

START_TIMEOUT_S = 60.0


def _wired(text: str, ports: dict[str, Any], journal: Path) -> str:
    return text + f"""
[robot]
host = "127.0.0.1"
modbus_port = {ports["modbus"]}
dashboard_port = {ports["dashboard"]}
[panel]
interface = "socketcand"
channel = "can0"
host = "127.0.0.1"
port = {ports["hub"]}
node_id = {ports["node"]}
[journal]
path = "{journal}"
min_free_mb = 0
"""


def full_resume(text: str, journal: Path, tmp: Path) -> dict[str, Any]:
    """Seconds from `cellctl run`'s process start to READY=1 and to the resumed shift's first
    scan, on `journal` (written for the cell `text`); None where it never got there."""
    from cellctl.runtime.sim.buscell import simulators

    src = tmp / "soak-cell.toml"
    src.write_text(text, encoding="utf-8")
    sock_path = tmp / "notify.sock"
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(str(sock_path))
    sock.settimeout(0.2)
    out: dict[str, Any] = {"resume_s": None, "resume_ready_s": None}
    try:
        with simulators(src, None, 1.0, tmp) as ports:
            cell = tmp / "soak-run.toml"
            cell.write_text(_wired(text, ports, journal), encoding="utf-8")
            log = (tmp / "run.log").open("wb")
            t0 = time.monotonic()
            p = subprocess.Popen(
                [sys.executable, "-m", "cellctl", "run", str(cell), "--startup-timeout", "30"],
                stdout=subprocess.DEVNULL, stderr=log, start_new_session=True,
                env={**os.environ, "NOTIFY_SOCKET": str(sock_path)})
            try:
                out.update(_watch(sock, p, t0))
            finally:
                if p.poll() is None:
                    os.killpg(p.pid, signal.SIGKILL)  # a crash: the worker goes with it
                p.wait(10)
                log.close()
    finally:
        sock.close()
    return out


def _watch(sock: socket.socket, p: subprocess.Popen[bytes], t0: float) -> dict[str, Any]:
    """READY=1's time, and the first scan's: the STATUS= after "running the shift"."""
    got: dict[str, Any] = {}
    running = False
    end = t0 + START_TIMEOUT_S
    while time.monotonic() < end and p.poll() is None:
        try:
            msg = sock.recv(65536).decode("utf-8", "replace")
        except TimeoutError:
            continue
        at = round(time.monotonic() - t0, 3)
        for line in msg.splitlines():
            if line == "READY=1":
                got.setdefault("resume_ready_s", at)
            elif line.startswith("STATUS="):
                if running:  # the per-scan STATUS: the resumed shift's first scan ran
                    got["resume_s"] = at
                    return got
                if line.startswith("STATUS=running the shift"):
                    running = True
                elif line.startswith("STATUS=resuming"):
                    got["resumed_at_job"] = line.split("job ", 1)[-1]
    got["resume_error"] = f"no first scan within {START_TIMEOUT_S:g} s (exit {p.poll()})"
    return got
