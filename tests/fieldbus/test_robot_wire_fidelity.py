"""`cellctl sim-robot` as strict as a real UR10e (DESIGN §7.1, issue 9 item 4), on the wire: a
plain pymodbus client and a raw Dashboard socket, never the controller's driver.

Local mode refusals, a protective stop that stays PAUSED until `play` (its unlock refused
within 5 s), a pendant pause and a safeguard stop that resume the task in hand, and torn
writes that show why the PC writes CMD_SEQ last.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

from drivers import ur_registers as ur
from sim_bus.ur_dashboard_server import LOCAL_REFUSED
from sim_bus.ur_states import UNLOCK_REFUSED
from tests.fieldbus.test_robot_wire_scenarios import Dashboard, regs, robot, until


def _scenario(tmp_path: Path, message: str, clears: float | None) -> Path:
    # T3 (3 s nominal in the fast cell) stopped 0.3 s after its start
    path = tmp_path / f"{message}.toml"
    path.write_text(f'[[events]]\njob = "J1"\nwhen = {{ on_start = "T3" }}\ndelay = 0.3\n'
                    f'source = "robot"\nmessage = "{message}"\n'
                    + (f"clears = {clears}\n" if clears else ""))
    return path


def _runs(log: Path) -> list[tuple[int, int, str]]:
    lines = log.read_text().splitlines() if log.exists() else []
    return [(r["seq"], r["program"], r["status"]) for r in map(json.loads, lines)]


def test_local_mode_answers_queries_and_refuses_actions(spawn: Any, tmp_path: Path) -> None:
    p, c, _ = robot(spawn, tmp_path, "--local-mode")
    dash = Dashboard(p.info["dashboard_port"])
    try:
        assert dash.ask("is in remote control") == "false"
        assert dash.ask("programState") == "PLAYING cellctl.urp"
        assert dash.ask("safetystatus") == "Safetystatus: NORMAL"
        for cmd in ("play", "stop", "pause", "load cellctl.urp", "power on", "brake release",
                    "unlock protective stop", "close safety popup"):
            assert dash.ask(cmd) == LOCAL_REFUSED, cmd
        assert LOCAL_REFUSED.startswith("Command is not allowed due to safety reasons")
        time.sleep(0.3)
        assert dash.ask("programState") == "PLAYING cellctl.urp"  # nothing was done
        assert regs(c, ur.ROBOT_MODE) == [ur.RobotMode.RUNNING]  # Modbus works as ever
    finally:
        dash.close()
        c.close()
    p2, c2, _ = robot(spawn, tmp_path)
    dash = Dashboard(p2.info["dashboard_port"])
    try:
        assert dash.ask("is in remote control") == "true"
    finally:
        dash.close()
        c2.close()


def test_a_protective_stop_stays_paused_until_play_and_keeps_its_task(spawn: Any,
                                                                       tmp_path: Path) -> None:
    p, c, log = robot(spawn, tmp_path, "--scenario",
                      str(_scenario(tmp_path, "protective_stop", None)))
    dash = Dashboard(p.info["dashboard_port"])
    try:
        c.write_registers(ur.CMD_CODE, [ur.Command.EXECUTE, 3, 1])
        c.write_registers(ur.CMD_SEQ, [1])
        assert until(lambda: regs(c, ur.IS_PROTECTIVE_STOPPED) == [1])
        stopped = time.monotonic()
        assert dash.ask("safetystatus") == "Safetystatus: PROTECTIVE_STOP"
        assert dash.ask("programState") == "PAUSED cellctl.urp"
        assert dash.ask("play") == "Failed to execute: play"
        assert dash.ask("close safety popup") == "closing safety popup"
        assert dash.ask("unlock protective stop") == UNLOCK_REFUSED  # within 5 s of the stop
        assert regs(c, ur.IS_PROTECTIVE_STOPPED) == [1]
        hb = regs(c, ur.HEARTBEAT)
        time.sleep(max(0.0, stopped + 5.3 - time.monotonic()))
        assert dash.ask("unlock protective stop") == "Protective stop releasing"
        assert dash.ask("safetystatus") == "Safetystatus: NORMAL"
        assert regs(c, ur.IS_PROTECTIVE_STOPPED) == [0]
        time.sleep(0.4)  # unlocked, but paused until play: the task does not move
        assert dash.ask("programState") == "PAUSED cellctl.urp"
        assert regs(c, ur.HEARTBEAT) == hb and regs(c, ur.STATUS) == [ur.Status.BUSY]
        assert dash.ask("play") == "Starting program"
        assert until(lambda: regs(c, ur.ACK_SEQ, 2) == [1, ur.Status.DONE], timeout=30)
    finally:
        dash.close()
        c.close()
    assert _runs(log) == [(1, 3, "done")]


def test_a_pendant_pause_resumes_the_task_on_play(spawn: Any, tmp_path: Path) -> None:
    p, c, log = robot(spawn, tmp_path)
    dash = Dashboard(p.info["dashboard_port"])
    try:
        c.write_registers(ur.CMD_CODE, [ur.Command.EXECUTE, 3, 1])
        c.write_registers(ur.CMD_SEQ, [1])
        assert until(lambda: regs(c, ur.ACK_SEQ, 2) == [1, ur.Status.BUSY])
        assert dash.ask("pause") == "Pausing program"
        assert until(lambda: dash.ask("programState") == "PAUSED cellctl.urp")
        assert dash.ask("safetystatus") == "Safetystatus: NORMAL"
        frozen = regs(c, ur.ACK_SEQ, 6)
        time.sleep(0.4)
        assert regs(c, ur.ACK_SEQ, 6) == frozen  # status, progress and heartbeat stand still
        assert dash.ask("play") == "Starting program"
        assert until(lambda: regs(c, ur.ACK_SEQ, 2) == [1, ur.Status.DONE], timeout=30)
    finally:
        dash.close()
        c.close()
    assert _runs(log) == [(1, 3, "done")]


def test_a_safeguard_stop_pauses_until_play_after_the_reset(spawn: Any, tmp_path: Path) -> None:
    p, c, log = robot(spawn, tmp_path, "--no-operator-play", "--scenario",
                      str(_scenario(tmp_path, "safeguard_stop", 0.6)))
    dash = Dashboard(p.info["dashboard_port"])
    try:
        c.write_registers(ur.CMD_CODE, [ur.Command.EXECUTE, 3, 1])
        c.write_registers(ur.CMD_SEQ, [1])
        assert until(lambda: dash.ask("safetystatus") == "Safetystatus: SAFEGUARD_STOP")
        assert dash.ask("programState") == "PAUSED cellctl.urp"
        # not a protective stop, not an emergency stop: the flags say nothing
        assert regs(c, ur.FLAGS_FIRST, ur.FLAGS_COUNT) == [1, 0, 0]
        assert until(lambda: dash.ask("safetystatus") == "Safetystatus: NORMAL", timeout=30)
        time.sleep(0.4)
        assert dash.ask("programState") == "PAUSED cellctl.urp"
        assert regs(c, ur.STATUS) == [ur.Status.BUSY]
        assert dash.ask("play") == "Starting program"
        assert until(lambda: regs(c, ur.ACK_SEQ, 2) == [1, ur.Status.DONE], timeout=30)
    finally:
        dash.close()
        c.close()
    assert _runs(log) == [(1, 3, "done")]


def test_torn_writes_run_the_previous_command_unless_cmd_seq_comes_last(spawn: Any,
                                                                         tmp_path: Path) -> None:
    # the hazard the write order of §7.1 closes: with the register-by-register model, one
    # request 128..131 shows the program the new CMD_SEQ beside the previous program number
    p, c, log = robot(spawn, tmp_path, "--torn-writes")
    try:
        c.write_registers(ur.CMD_CODE, [ur.Command.EXECUTE, 1, 1])  # the PC's order
        c.write_registers(ur.CMD_SEQ, [1])
        assert until(lambda: regs(c, ur.ACK_SEQ, 2) == [1, ur.Status.DONE], timeout=30)
        c.write_registers(ur.CMD_CODE, [ur.Command.EXECUTE, 2, 1])
        c.write_registers(ur.CMD_SEQ, [2])
        assert until(lambda: regs(c, ur.ACK_SEQ, 2) == [2, ur.Status.DONE], timeout=30)
        c.write_registers(ur.CMD_SEQ, [3, ur.Command.EXECUTE, 3, 1])  # CMD_SEQ first: torn
        assert until(lambda: regs(c, ur.ACK_SEQ, 2) == [3, ur.Status.DONE], timeout=30)
        assert regs(c, ur.STATUS_PROGRAM) == [2]  # seq 3 ran program 2 again
    finally:
        c.close()
    assert _runs(log) == [(1, 1, "done"), (2, 2, "done"), (3, 2, "done")]
