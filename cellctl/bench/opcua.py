"""`bench` part `opcua` (DESIGN §9): scan → client data-change notification, and the scan's
jitter with 5 subscribed clients against the same run without.

The paper's cell runs on the in-process simulated cell on the wall clock (as `bench scan`),
its snapshot served by the OPC UA server on its own thread (the open endpoint on 127.0.0.1:
the figure is the face's, not the cipher's). Five sessions in another process (a SCADA's
own PC) subscribe at a 50 ms publishing interval (a fast SCADA's). Each notification's
latency is its arrival minus its source timestamp, the wall time of the scan that published
the value. The scan's p99 lateness is measured once without the server and clients, once
with them.
"""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

from cellctl.bench.opcua_clients import PUBLISHING_MS
from cellctl.core.assignment.solve import solve_job
from cellctl.core.cellfile import load_cell
from cellctl.core.scenario import NOMINAL
from cellctl.examples import PAPER_CELL  # noqa: E402 - package data, also in a wheel
from cellctl.runtime.scan.clock import RealClock
from cellctl.runtime.scan.loop import ScanRunner
from cellctl.runtime.sim.simulate import fixed_planner, milp_planner
from cellctl.runtime.sim.world import SimWorld
from cellctl.runtime.sim.wrist import sim_monitor

CLIENTS = 5


def _p(xs: list[float], q: float) -> float:
    s = sorted(xs)
    return s[int(q * (len(s) - 1))] if s else 0.0


def _runner(cell: Any, seconds: float) -> ScanRunner:
    first = cell.shift[0]
    planner = fixed_planner({first: solve_job(cell, first)}, then=milp_planner)
    world = SimWorld(cell, NOMINAL)
    return ScanRunner(cell, world, RealClock(), planner, sim_monitor(cell, world),
                      max_time_s=seconds)


def _jitter_ms(r: ScanRunner) -> float:
    return _p([x * 1e3 for x in r.stats.lateness], 0.99)


def run(quick: bool) -> dict:
    from cellctl.runtime.faces.cell_snapshot import SnapshotBoard
    from cellctl.runtime.faces.opcua_config import sim_config
    from cellctl.runtime.faces.opcua_server import PlantServer
    from cellctl.runtime.faces.publish import SnapshotPublisher
    from cellctl.runtime.ports.plant import PlantInbox

    cell = load_cell(PAPER_CELL)
    seconds = 3.0 if quick else 10.0
    base = _runner(cell, seconds)
    base.run()
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with tempfile.TemporaryDirectory(prefix="cellctl-bench-opcua-") as tmp:
        cfg = sim_config(cell, port)
        cfg.pki = Path(tmp) / "pki"
        board = SnapshotBoard()
        server = PlantServer(cell, board, PlantInbox(), cfg)
        server.start()
        try:
            p = subprocess.Popen([sys.executable, "-m", "cellctl.bench.opcua_clients",
                                  cfg.endpoint, str(CLIENTS), str(seconds)],
                                 stdout=subprocess.PIPE, text=True)
            try:
                assert p.stdout is not None
                ready = json.loads(p.stdout.readline() or "{}")
                if not ready.get("ready"):
                    raise RuntimeError("the bench's OPC UA clients did not start")
                runner = _runner(cell, seconds)  # its clock starts now
                SnapshotPublisher(runner, board)
                cpu0 = server.cpu_s
                runner.run()
                server_cpu = (server.cpu_s - cpu0) / seconds
                latency = json.loads(p.stdout.readline() or "{}").get("latency_ms", [])
            finally:
                p.kill()
                p.wait(10)
        finally:
            server.stop()
    return {"notify_ms_p50": round(_p(latency, 0.5), 3),
            "notify_ms_p99": round(_p(latency, 0.99), 3),
            "notify_ms_max": round(max(latency, default=0.0), 3),
            "notifications": len(latency),
            "scan_jitter_p99_ms": round(_jitter_ms(base), 3),
            "scan_jitter_p99_ms_5_clients": round(_jitter_ms(runner), 3),
            "server_cpu_fraction": round(server_cpu, 4),  # of one core, load-independent
            "clients": CLIENTS, "publishing_ms": PUBLISHING_MS, "seconds": seconds}
