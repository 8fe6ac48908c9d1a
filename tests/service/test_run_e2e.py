"""`cellctl run` end to end: every part its own process over loopback (sim-bus, sim-robot,
sim-panel with a scenario, the controller), the shift checked by the invariants, the journal
read back by `cellctl report`, and the controller killed with -9 at several moments and
restarted: the shift completes, every task once, no robot program run twice."""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from cellrun import (  # noqa: E402
    EXAMPLES,
    check_no_program_twice,
    check_shift,
    finish,
    kill9,
    report,
    start_run,
    wait_journal,
)
from wired import wired_cell_file  # noqa: E402

from cellctl.runtime.sim.buscell import simulators  # noqa: E402

SPEED = 20.0
pytestmark = pytest.mark.timeout(600)


def _setup(tmp: Path, scenario: str):
    robot_log = tmp / "robot-runs.jsonl"
    cm = simulators(EXAMPLES / "paper_cell.toml", EXAMPLES / "scenarios" / scenario, SPEED,
                    tmp, robot_args=("--log", str(robot_log)))
    return cm, robot_log


class _NotifySocket:
    """systemd's side of sd_notify: a bound datagram socket that keeps what it receives."""

    def __init__(self, path: Path) -> None:
        import socket
        import threading

        self.path = str(path)
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self.sock.bind(self.path)
        self.sock.settimeout(0.2)
        self.got: list[str] = []
        self._stop = False
        self.t = threading.Thread(target=self._recv, daemon=True)
        self.t.start()

    def _recv(self) -> None:
        while not self._stop:
            try:
                self.got.append(self.sock.recv(4096).decode())
            except OSError:
                continue

    def close(self) -> None:
        self._stop = True
        self.t.join(2)
        self.sock.close()


def test_run_completes_the_shift_over_the_buses(tmp_path: Path) -> None:
    cm, robot_log = _setup(tmp_path, "t5_slow.toml")
    notify = _NotifySocket(tmp_path / "notify.sock")
    try:
        with cm as ports:
            journal = tmp_path / "journal.sqlite"
            cell = wired_cell_file(tmp_path / "cell.toml", ports, journal)
            env = {"NOTIFY_SOCKET": notify.path, "WATCHDOG_USEC": "1000000"}
            p = start_run(cell, SPEED, tmp_path / "run.log", "--json", env=env)
            wait_journal(journal, lambda rs: sum(r["kind"] == "task_ended" for r in rs) >= 2,
                         proc=p)
            live = report(journal)  # the journal of a running service, read-only
            assert live["journal"]["complete"] is False and live["jobs"][0]["job"] == "J1"
            assert any(e["outcome"] == "done" for e in live["jobs"][0]["timeline"])
            rc, out = finish(p)
            assert rc == 0, (tmp_path / "run.log").read_text()[-3000:]
            # started again on the complete journal (a reboot): reported, never run twice
            runs_before = robot_log.read_text()
            rc2, out2 = finish(start_run(cell, SPEED, tmp_path / "run2.log", "--json"),
                               timeout=60)
            assert rc2 == 0 and json.loads(out2)["jobs"] == json.loads(out)["jobs"]
            assert "complete" in (tmp_path / "run2.log").read_text()
            assert robot_log.read_text() == runs_before
    finally:
        notify.close()
    lines = [ln for msg in notify.got for ln in msg.splitlines()]
    assert "READY=1" in lines
    status = [ln for ln in lines if ln.startswith("STATUS=")]
    ready_at = lines.index("READY=1")
    assert any("start-up check passed: panel heartbeat" in s for s in status)
    assert any(s.startswith("STATUS=running: job J1") for s in status)
    assert any(s.startswith("STATUS=planning") for s in status)
    assert lines.count("WATCHDOG=1") >= 5 and lines.index("WATCHDOG=1") > ready_at
    result = json.loads(out)
    check_shift(result, cell)
    check_no_program_twice(robot_log, cell)
    # T5 really lasts 15 s in this scenario (DESIGN §3.4's paper check), over the buses
    t5 = next(e for e in result["jobs"][0]["timeline"] if e["task"] == "T5")
    # (nominal 10 s; how much longer than 15 the cell clock saw it is the machine's load at
    # x20, so only the lower bound is the scenario's)
    assert t5["agent"] == "human" and t5["end"] - t5["start"] > 14.0
    rep = report(journal)
    assert rep["jobs"] == result["jobs"] and rep["shift"] == result["shift"]
    assert rep["journal"]["complete"] is True


def _mid_robot_task(recs: list[dict]) -> bool:
    written = [r for r in recs if r["kind"] == "robot_written" and r.get("code") == 1]
    return bool(written) and not any(r["kind"] == "robot_finished"
                                     and r["seq"] == written[-1]["seq"] for r in recs)


def _command_just_given(recs: list[dict]) -> bool:
    cmds = [i for i, r in enumerate(recs) if r["kind"] == "robot_command"
            and r["code"] == "execute"]
    return len(cmds) >= 3 and recs[-1]["kind"] in ("robot_command", "execution",
                                                   "task_started")


def _planning_second_job(recs: list[dict]) -> bool:
    return any(r["kind"] == "plan_asked" and r["position"] == 2 for r in recs) and not any(
        r["kind"] == "job_started" and r["position"] == 2 for r in recs)


@pytest.mark.parametrize("moment", [_mid_robot_task, _command_just_given,
                                    _planning_second_job],
                         ids=["mid-task", "command-written", "planning"])
def test_run_survives_kill9_and_resumes(tmp_path: Path, moment) -> None:
    cm, robot_log = _setup(tmp_path, "t5_slow.toml")
    with cm as ports:
        journal = tmp_path / "journal.sqlite"
        # the paper's plain model plans J2 in about half a second (the planner's own
        # exact search in milliseconds): a planning the test can catch and kill
        cell = wired_cell_file(tmp_path / "cell.toml", ports, journal, formulation="plain")
        log = tmp_path / "run.log"
        p = start_run(cell, SPEED, log)
        wait_journal(journal, moment, proc=p)
        kill9(p)
        rc, out = finish(start_run(cell, SPEED, log, "--json"))
        assert rc == 0, log.read_text()[-4000:]
    result = json.loads(out)
    check_shift(result, cell)
    check_no_program_twice(robot_log, cell)
    # job quality carries on: J2 was planned from J1's real values
    _, recs = __import__("cellctl.runtime.service.journal", fromlist=["x"]).read_journal(journal)
    ended = [r for r in recs if r["kind"] == "job_ended"]
    asked = [r for r in recs if r["kind"] == "plan_asked" and r["position"] == 2]
    assert asked and asked[-1]["state"] == ended[0]["state"]
    assert report(journal)["jobs"] == result["jobs"]


@pytest.mark.parametrize("on_stop", ["finish", "abort"])
def test_sigterm_leaves_the_robot_safe_and_the_shift_resumable(tmp_path: Path,
                                                               on_stop: str) -> None:
    import signal

    from cellrun import programs_run

    from cellctl.runtime.service.journal import read_journal

    cm, robot_log = _setup(tmp_path, "t5_slow.toml")
    with cm as ports:
        journal = tmp_path / "journal.sqlite"
        cell = wired_cell_file(tmp_path / "cell.toml", ports, journal, on_stop=on_stop)
        log = tmp_path / "run.log"
        p = start_run(cell, SPEED, log)
        recs = wait_journal(journal, _mid_robot_task, proc=p)
        seq = [r for r in recs if r["kind"] == "robot_written"][-1]["seq"]
        p.send_signal(signal.SIGTERM)
        rc, _ = finish(p, timeout=60)
        assert rc == 0, log.read_text()[-3000:]
        _, recs = read_journal(journal)
        assert recs[-1]["kind"] == "stopped" and recs[-1]["mode"] == on_stop
        # the robot is safe: the command in hand ended (done, or aborted and then homed)
        ended = [r for r in recs if r["kind"] == "robot_finished"]
        runs = programs_run(robot_log)
        if on_stop == "finish":
            assert any(r["seq"] == seq and r["status"] == 2 for r in ended)
        else:
            assert runs[-1]["program"] == 99 and runs[-1]["status"] == "done"
            assert any(r["status"] == "aborted" for r in runs)
        rc, out = finish(start_run(cell, SPEED, log, "--json"))
        assert rc == 0, log.read_text()[-3000:]
    result = json.loads(out)
    check_shift(result, cell)
    check_no_program_twice(robot_log, cell)


def test_run_through_a_robot_failure_and_an_emergency_stop(tmp_path: Path) -> None:
    robot_log = tmp_path / "robot-runs.jsonl"
    scen = Path(__file__).resolve().parent / "robot_faults.toml"
    with simulators(EXAMPLES / "paper_cell.toml", scen, SPEED, tmp_path,
                    robot_args=("--log", str(robot_log))) as ports:
        journal = tmp_path / "journal.sqlite"
        cell = wired_cell_file(tmp_path / "cell.toml", ports, journal)
        rc, out = finish(start_run(cell, SPEED, tmp_path / "run.log", "--json"))
        assert rc == 0, (tmp_path / "run.log").read_text()[-3000:]
    result = json.loads(out)
    check_shift(result, cell)
    check_no_program_twice(robot_log, cell)
    j1, j2 = result["jobs"]
    t4 = [(e["agent"], e["outcome"]) for e in j1["timeline"] if e["task"] == "T4"]
    assert t4 == [("robot", "failed"), ("human", "done")]  # the robot's delegate, taken
    cut = [e for e in j2["timeline"] if e["outcome"] == "aborted"]
    assert len(cut) == 1 and cut[0]["agent"] == "robot"  # the e-stop lost one task: redone
    homes = [e for e in j2["timeline"] if e["task"] == "home"]
    assert len(homes) == 1 and homes[0]["start"] >= cut[0]["end"]


def test_run_stays_up_after_the_shift_until_sigterm(tmp_path: Path) -> None:
    import signal
    import subprocess
    import time

    cm, _ = _setup(tmp_path, "t5_slow.toml")
    with cm as ports:
        journal = tmp_path / "journal.sqlite"
        cell = wired_cell_file(tmp_path / "cell.toml", ports, journal)
        log = tmp_path / "run.log"
        p = subprocess.Popen([sys.executable, "-m", "cellctl", "run", str(cell), "--speed",
                              f"{SPEED:g}"], stdout=subprocess.PIPE, stderr=log.open("ab"))
        try:
            wait_journal(journal, lambda rs: any(r["kind"] == "shift_ended" for r in rs),
                         timeout=180, proc=p)
            # still up and still beating after the shift: heartbeats heard on the hub for
            # longer than the panel's consumer timeout (1 s). How regular they are under load
            # is bench's figure, so the count and the span are checked, not the gaps.
            ended = time.time()
            beats = _controller_beats(ports["hub"], lambda b: len(b) >= 5 and b[-1] - ended > 1.5)
            assert len(beats) >= 5 and beats[-1] - ended > 1.5, beats
            assert p.poll() is None
            assert "shift complete" in log.read_text()
            p.send_signal(signal.SIGTERM)
            assert p.wait(30) == 0
        finally:
            if p.poll() is None:
                p.kill()
                p.wait(10)
            p.stdout.close()


def _controller_beats(hub_port: int, enough: Callable[[list[float]], bool]) -> list[float]:
    """The hub's stamps of the controller's heartbeats (0x701) heard from now until
    `enough(stamps)`, through python-can's socketcand client (60 s: a hang guard)."""
    import can

    bus = can.Bus(interface="socketcand", host="127.0.0.1", port=hub_port, channel="can0")
    beats: list[float] = []
    try:
        end = time.monotonic() + 60
        while not enough(beats) and time.monotonic() < end:
            m = bus.recv(0.1)
            if m is not None and m.arbitration_id == 0x701:
                beats.append(m.timestamp)
    finally:
        bus.shutdown()
    return beats
