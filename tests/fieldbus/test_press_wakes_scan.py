"""A panel press is scanned when it arrives, not at the next scan deadline (issue 21, DESIGN §9:
panel button → robot command written within one scan, p99 ≤ 15 ms at a 10 ms period).

Over the wires: the CAN hub and the simulated UR10e as processes, the controller in this
process on a real clock, and a stand-in panel node (the bench's) on python-can's socketcand
client. The scan period is made long (500 ms) so that the point is the cause, not the timing:
a DELEGATE pressed between two deadlines is read by a scan the press woke, so its message
time (the scan's cell time, journaled with the answer) lies off the 500 ms grid, and the
robot's command follows it. With the wake-up unhooked the same press waits for the next
deadline: its message time is on the grid — the test tells the two apart.
"""

from __future__ import annotations

import threading
import time
from pathlib import Path
from typing import Any

import pytest

from cellctl.bench.bus import NODE, _cell_text, _Panel
from cellctl.core.cellfile import load_cell
from cellctl.core.scheduler.given import given_plan
from cellctl.runtime.sim.buscell import SimProcess
from drivers.panel_codec import ButtonCommand, CellState

PERIOD_S = 0.5
pytestmark = pytest.mark.timeout(180)


def _until(cond: Any, timeout: float) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.005)
    return False


def _press_once(tmp_path: Path, wake: bool) -> tuple[list[dict[str, Any]], int]:
    """One DELEGATE on a 500 ms scan; the journal's reply records and the woken scans."""
    from cellctl.runtime.service.controller import Controller
    from cellctl.runtime.service.journal import Journal, read_journal

    base = tmp_path / "cell.toml"
    base.write_text(_cell_text(2).replace("scan_period_ms = 10", "scan_period_ms = 500"),
                    encoding="utf-8")
    hub = SimProcess(["sim-bus", "--port", "0"], tmp_path)
    robot = None
    try:
        robot = SimProcess(["sim-robot", "--cell", str(base), "--port", "0",
                            "--dashboard-port", "0"], tmp_path)
        wired = tmp_path / "wired.toml"
        wired.write_text(base.read_text() + f"""
[robot]
host = "127.0.0.1"
modbus_port = {robot.info["port"]}
dashboard_port = {robot.info["dashboard_port"]}
[panel]
interface = "socketcand"
host = "127.0.0.1"
port = {hub.info["port"]}
channel = "can0"
node_id = {NODE}
sdo_setup = false
""", encoding="utf-8")
        cell = load_cell(wired)
        jd = list(cell.jobs["JD"].tasks)
        panel = _Panel(hub.info["port"])
        panel.start()
        journal = Journal.open(tmp_path / "journal.sqlite", cell)
        ctl = Controller(cell, first_plan=lambda c, job, st: given_plan(c, job, [jd], [[]], st)
                         if job == "JD" else None, journal=journal)
        if not wake:
            ctl.panel.on_press = None
        try:
            ctl.start(30.0, lambda *_: None)
            done = threading.Event()

            def operate() -> None:
                try:
                    shown = lambda: panel.shown()  # noqa: E731
                    assert _until(lambda: shown() is not None and shown().task != 0
                                  and shown().cell_state == CellState.RUNNING
                                  and ctl.runner.robot.ready, 60.0)
                    # a quarter period after a deadline: far from either grid point
                    t = ctl.clock.now()
                    time.sleep((PERIOD_S - t % PERIOD_S) + PERIOD_S / 4)
                    written = len(ctl.poller.written_log)
                    panel.press(ButtonCommand.DELEGATE, 1)
                    assert _until(lambda: len(ctl.poller.written_log) > written, 10.0)
                finally:
                    done.set()
                    ctl.stop("abort")

            th = threading.Thread(target=operate, daemon=True)
            th.start()
            ctl.run()
            th.join(10)
            assert done.is_set()
        finally:
            ctl.close()
            panel.close()
        woken = ctl.runner.stats.woken
        _, records = read_journal(tmp_path / "journal.sqlite")
        replies = [r for r in records if r["kind"] == "reply" and r.get("message") == "delegate"]
        return replies, woken
    finally:
        if robot is not None:
            robot.stop()
        hub.stop()


def _on_grid(t: float) -> bool:
    r = t % PERIOD_S
    return min(r, PERIOD_S - r) < 1e-6


def test_a_press_wakes_the_scan_and_its_command_goes_out_before_the_deadline(
        tmp_path: Path) -> None:
    replies, woken = _press_once(tmp_path, wake=True)
    assert len(replies) == 1 and replies[0]["accepted"], replies
    assert woken >= 1
    assert not _on_grid(replies[0]["msg_time"]), replies[0]  # read by the scan it woke


def test_without_the_wake_up_the_press_waits_for_the_deadline(tmp_path: Path) -> None:
    replies, woken = _press_once(tmp_path, wake=False)
    assert len(replies) == 1 and replies[0]["accepted"], replies
    assert woken == 0
    assert _on_grid(replies[0]["msg_time"]), replies[0]
