"""`cellctl run` through the faults of a real cell, each part its own process over loopback:
the robot server killed and restarted mid-task, the CAN hub restarted, the panel lost and
back, a protective stop. Each is survived — the shift completes with every task exactly once
and no robot program run twice — and the controller's heartbeat, heard on the bus by a
listener of the test's own, never pauses for the panel's consumer timeout (1 s)
while the bus is up: the I/O threads are never held by a reconnect, a plan or a stalled scan.
(The 250 ms figure of DESIGN §9 is a performance target: `cellctl bench` measures it, a loaded
test machine cannot promise it.)"""

from __future__ import annotations

import json
import sys
import threading
import time
from pathlib import Path

import can
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from cellrun import (  # noqa: E402
    EXAMPLES,
    check_no_program_twice,
    check_shift,
    finish,
    start_run,
    wait_journal,
)
from wired import wired_cell_file  # noqa: E402

from cellctl.runtime.sim.buscell import SimProcess, simulators  # noqa: E402

SPEED = 20.0
pytestmark = pytest.mark.timeout(600)
# the panel's consumer timeout: a longer silence the panel acts on (EMCY, pre-operational);
# shorter gaps are the machine's load, and bench's figure
HEARTBEAT_GAP_MAX_S = 1.0


class HeartbeatListener:
    """Hears the controller's heartbeat (0x701) on the hub through python-can's socketcand
    client; the longest gap between two heartbeats heard on one connection, by the hub's
    stamps (when the hub had the frame: this listener's own delays do not count)."""

    def __init__(self, port: int) -> None:
        self.port = port
        self.gap_max = 0.0
        self.heard = 0
        self._stop = threading.Event()
        self._t = threading.Thread(target=self._run, daemon=True)
        self._t.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                bus = can.Bus(interface="socketcand", host="127.0.0.1", port=self.port,
                              channel="can0")
            except Exception:  # noqa: BLE001 - the hub is being restarted
                time.sleep(0.2)
                continue
            last = None
            quiet_since = time.monotonic()
            try:
                while not self._stop.is_set():
                    msg = bus.recv(timeout=0.05)
                    now = time.monotonic()
                    if msg is None:
                        if now - quiet_since > 1.0:
                            break  # a dead hub: python-can's client returns None at once
                        continue
                    quiet_since = now
                    if msg.arbitration_id == 0x701:
                        if last is not None:
                            self.gap_max = max(self.gap_max, msg.timestamp - last)
                        last = msg.timestamp
                        self.heard += 1
            finally:
                bus.shutdown()

    def close(self) -> None:
        self._stop.set()
        self._t.join(5)


def _restart(proc: SimProcess, port_flag: str, port: int, log_dir: Path) -> SimProcess:
    args = list(proc.args)
    i = args.index(port_flag)
    args[i + 1] = str(port)
    if "--dashboard-port" in args:
        j = args.index("--dashboard-port")
        args[j + 1] = str(proc.info["dashboard_port"])
    return SimProcess(args, log_dir)


def _scenario(tmp: Path, extra: str = "") -> Path:
    p = tmp / "scenario.toml"
    p.write_text((EXAMPLES / "scenarios" / "t5_slow.toml").read_text() + extra)
    return p


def _shift(tmp: Path, scenario: Path, during) -> dict:
    robot_log = tmp / "robot-runs.jsonl"
    with simulators(EXAMPLES / "paper_cell.toml", scenario, SPEED, tmp,
                    robot_args=("--log", str(robot_log))) as ports:
        journal = tmp / "journal.sqlite"
        cell = wired_cell_file(tmp / "cell.toml", ports, journal)
        listener = HeartbeatListener(ports["hub"])
        try:
            p = start_run(cell, SPEED, tmp / "run.log", "--json")
            extra = during(ports, journal, p, tmp) or {}
            rc, out = finish(p)
        finally:
            listener.close()
            for proc in extra.get("procs", ()):
                proc.stop()
        assert rc == 0, (tmp / "run.log").read_text()[-4000:]
    result = json.loads(out)
    check_shift(result, cell)
    check_no_program_twice(robot_log, cell)
    assert listener.heard > 20
    if not extra.get("hub_restarted"):
        assert listener.gap_max <= HEARTBEAT_GAP_MAX_S, listener.gap_max
    result["_records"] = __import__("cellctl.runtime.service.journal",
                                    fromlist=["x"]).read_journal(journal)[1]
    return result


def _mid_task(recs: list[dict]) -> bool:
    """The robot has taken an execute (ACK_SEQ seen) and not finished it."""
    w = [r for r in recs if r["kind"] == "robot_taken" and r.get("code") == 1]
    return len(w) >= 2 and not any(r["kind"] == "robot_finished" and r["seq"] == w[-1]["seq"]
                                   for r in recs)


def test_robot_server_killed_and_restarted_mid_task(tmp_path: Path) -> None:
    def during(ports, journal, p, tmp):
        wait_journal(journal, _mid_task, proc=p)
        robot = ports["procs"]["robot"]
        robot.p.kill()
        robot.p.wait(5)
        time.sleep(1.0)
        return {"procs": [_restart(robot, "--port", ports["modbus"], tmp)]}

    result = _shift(tmp_path, _scenario(tmp_path), during)
    kinds = [r["kind"] for r in result["_records"]]
    assert "robot_fault" in kinds and "robot_cleared" in kinds
    assert "robot_lost" in kinds  # the restarted robot had lost the task: redone, not lost


def test_hub_restarted(tmp_path: Path) -> None:
    def during(ports, journal, p, tmp):
        wait_journal(journal, _mid_task, proc=p)
        hub = ports["procs"]["hub"]
        hub.p.kill()
        hub.p.wait(5)
        time.sleep(0.5)
        return {"procs": [_restart(hub, "--port", ports["hub"], tmp)], "hub_restarted": True}

    result = _shift(tmp_path, _scenario(tmp_path), during)
    kinds = [r["kind"] for r in result["_records"]]
    assert "panel_lost" in kinds and "panel_online" in kinds


def test_panel_lost_and_back_pauses_at_the_level_boundary(tmp_path: Path) -> None:
    def during(ports, journal, p, tmp):
        wait_journal(journal, _mid_task, proc=p)
        panel = ports["procs"]["panel"]
        panel.p.kill()
        panel.p.wait(5)
        time.sleep(2.5)  # > heartbeat_timeout_ms: the controller has noticed
        return {"procs": [SimProcess(list(panel.args), tmp)]}

    result = _shift(tmp_path, _scenario(tmp_path), during)
    recs = result["_records"]
    lost = next(i for i, r in enumerate(recs) if r["kind"] == "panel_lost")
    back = next(i for i, r in enumerate(recs) if r["kind"] == "panel_online" and i > lost)
    # while the panel was lost no level began: every task started in between belongs to the
    # level that was running when it was lost
    levels = {r["level"] for r in recs[lost:back] if r["kind"] == "task_started"}
    before = [r["level"] for r in recs[:lost] if r["kind"] == "task_started"]
    assert levels <= {before[-1]}, (levels, before[-1])


def test_protective_stop_holds_the_task_and_resumes(tmp_path: Path) -> None:
    scen = _scenario(tmp_path, """
[[events]]
job = "J1"
when = { on_start = "T4" }
delay = 3.0
source = "robot"
message = "protective_stop"
task = "T4"
clears = 4.0
""")

    def during(ports, journal, p, tmp):
        return None

    result = _shift(tmp_path, scen, during)
    kinds = [r for r in result["_records"] if r["kind"] == "robot_fault"]
    assert kinds and kinds[0]["fault"] == "protective_stop"
    t4 = [e for e in result["jobs"][0]["timeline"] if e["task"] == "T4"]
    assert [e["outcome"] for e in t4] == ["done"]  # paused, not stopped: never aborted
    assert t4[0]["end"] - t4[0]["start"] >= 12.0 + 4.0 - 1.0  # held by the stop
