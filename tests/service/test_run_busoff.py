"""Bus-off on the simulated CAN bus (DESIGN §7.2 bus supervision): the hub goes off while the
next job is planned; the controller reports and journals the error frame, restarts its
interface with back-off (the hub refuses it while off), the cell holds the next level at its
boundary saying why, and resumes once the panel is heard again. `cellctl sim-bus --bus-off`
is the command that asks a running hub for it."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import time
from pathlib import Path

import can
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from cellrun import EXAMPLES, check_shift, finish, start_run, wait_journal  # noqa: E402
from wired import wired_cell_file  # noqa: E402

from cellctl.runtime.service.journal import read_journal  # noqa: E402
from cellctl.runtime.sim.buscell import simulators  # noqa: E402

SPEED = 20.0
pytestmark = pytest.mark.timeout(300)


def hub_says(port: int, line: str) -> None:
    with socket.create_connection(("127.0.0.1", port), timeout=2.0) as s:
        s.recv(64)
        s.sendall(line.encode())
        assert b"ok" in s.recv(64)


def test_bus_off_pauses_at_the_level_boundary_and_the_cell_resumes(tmp_path: Path) -> None:
    with simulators(EXAMPLES / "paper_cell.toml", None, SPEED, tmp_path) as ports:
        journal = tmp_path / "journal.sqlite"
        # the paper's plain model: J2's planning lasts long enough to go bus-off during it
        cell = wired_cell_file(tmp_path / "cell.toml", ports, journal, formulation="plain")
        p = start_run(cell, SPEED, tmp_path / "run.log", "--json")
        wait_journal(journal, lambda rs: any(r["kind"] == "plan_asked" and r["position"] == 2
                                             for r in rs), proc=p)
        # off long enough to outlast the planning of J2 even on a loaded machine
        hub_says(ports["hub"], "< busoff 10 >")
        rc, out = finish(p)
        assert rc == 0, (tmp_path / "run.log").read_text()[-4000:]
    result = json.loads(out)
    check_shift(result, cell)
    _, recs = read_journal(journal)
    kinds = [r["kind"] for r in recs]
    errors = [r for r in recs if r["kind"] == "can_error"]
    assert errors and errors[0]["state"] == "bus_off", errors
    hold = next(r for r in recs if r["kind"] == "hold" and r["why"] == "panel")
    assert "bus-off" in hold["reason"]
    started2 = next(i for i, r in enumerate(recs) if r["kind"] == "job_started"
                    and r["position"] == 2)
    i_hold, i_release = recs.index(hold), kinds.index("release", recs.index(hold))
    assert kinds.index("can_error") < i_hold and started2 <= i_hold + 1
    # nothing of J2 started before the panel was back (the level held at its boundary)
    first_j2_task = next(i for i, r in enumerate(recs) if i > started2
                         and r["kind"] == "task_started")
    assert i_release < first_j2_task
    # released by the panel heard again after the restart (the same scan)
    release_t = recs[i_release]["t"]
    assert any(r["kind"] == "panel_online" and r["t"] == release_t for r in recs[i_hold:])
    assert "bus-off" in (tmp_path / "run.log").read_text()


def test_sim_bus_bus_off_command(tmp_path: Path) -> None:
    hub = subprocess.Popen([sys.executable, "-m", "cellctl", "sim-bus", "--port", "0"],
                           stdout=subprocess.PIPE, text=True)
    try:
        port = json.loads(hub.stdout.readline())["port"]
        bus = can.Bus(interface="socketcand", host="127.0.0.1", port=port, channel="can0")
        try:
            time.sleep(0.2)
            r = subprocess.run([sys.executable, "-m", "cellctl", "sim-bus", "--port", str(port),
                                "--bus-off", "3"], capture_output=True, text=True, timeout=60)
            assert r.returncode == 0 and json.loads(r.stdout)["ok"], r.stderr
            msg = bus.recv(timeout=5)
            assert msg is not None and msg.is_error_frame and msg.arbitration_id & 0x40
            with pytest.raises(can.CanError):  # a restart is refused while the bus is off
                can.Bus(interface="socketcand", host="127.0.0.1", port=port, channel="can0")
        finally:
            bus.shutdown()
        bad = subprocess.run([sys.executable, "-m", "cellctl", "sim-bus", "--port", "1",
                              "--bus-off", "1"], capture_output=True, text=True, timeout=60)
        assert bad.returncode == 2 and "no hub" in bad.stderr
    finally:
        hub.terminate()
        hub.wait(10)
        hub.stdout.close()
