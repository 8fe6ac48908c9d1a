"""A resumed shift never counts a robot task done that never ran (issue 20, DESIGN §8): the
robot holds the previous shift's last command (CMD_SEQ = ACK_SEQ, STATUS done) when the
controller died between journaling the next shift's first command and writing it. Every
part is its own process over loopback; the journal is a real SQLite file in the state such a
crash leaves (the records a scan commits before its output goes out); the robot's registers
are what the previous shift left. The task is run, not counted."""

from __future__ import annotations

import asyncio
import json
import subprocess
import sys
from collections import Counter
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from cellrun import (  # noqa: E402
    EXAMPLES,
    check_shift,
    finish,
    programs_run,
    start_run,
)
from wired import wired_cell_file  # noqa: E402

from cellctl.core.cellfile import load_cell  # noqa: E402
from cellctl.core.jobquality import initial_state  # noqa: E402
from cellctl.runtime.service.journal import Journal  # noqa: E402
from cellctl.runtime.service.record import state_to_json  # noqa: E402
from cellctl.runtime.sim.buscell import simulators  # noqa: E402

SPEED = 20.0
pytestmark = pytest.mark.timeout(400)


def _registers(port: int) -> list[int]:
    from pymodbus.client import AsyncModbusTcpClient

    async def read() -> list[int]:
        c = AsyncModbusTcpClient("127.0.0.1", port=port, timeout=2)
        await c.connect()
        try:
            rr = await c.read_holding_registers(128, count=10, device_id=1)
            return list(rr.registers)
        finally:
            c.close()
    return asyncio.run(read())


def _crashed_before_the_write(cell_file: Path, seq: int) -> str:
    """Journal the next shift up to its first robot command, as the controller commits it
    before the write (with the CMD_SEQ it chose: one the robot holds in neither register)."""
    cell = load_cell(cell_file)
    job = cell.shift[0]
    out = subprocess.run([sys.executable, "-m", "cellctl", "plan", str(cell_file), "--job",
                          job, "--json"], capture_output=True, text=True, timeout=120,
                         check=True)
    plan = json.loads(out.stdout)
    first = next(lv["robot"][0] for lv in plan["levels"] if lv["robot"])
    level = next(k for k, lv in enumerate(plan["levels"]) if lv["robot"])
    task = cell.tasks[first]
    state = state_to_json(initial_state({}, 0.0, metrics=[m.name for m in cell.metrics]))
    j = Journal.open(Path(str(cell.journal["path"])), cell)
    j.new_shift()
    for rec in (
        {"kind": "shift_started", "t": 0.0, "cell": cell.name, "speed": SPEED,
         "cell_path": str(cell_file)},
        {"kind": "plan_asked", "job": job, "position": 1, "state": state},
        {"kind": "job_started", "t": 0.0, "job": job, "position": 1, "plan": plan},
        {"kind": "task_started", "t": 0.0, "agent": "robot", "task": first,
         "level": level + 1},
        {"kind": "execution", "t": 0.0, "job": job, "execution": {
            "human": [lv["human"] for lv in plan["levels"]],
            "robot": [[t for t in lv["robot"] if t != first] for lv in plan["levels"]],
            "level": level,
            "in_hand": {"human": None, "robot": first}, "finished": [], "pulled": []}},
        {"kind": "robot_command", "t": 0.0, "code": "execute", "task": first,
         "level": level + 1, "seq": seq, "program": task.robot.program or task.number,
         "job": 1},
    ):
        j.add(rec)
    j.commit()
    j.close()
    return first


def test_the_previous_shifts_command_is_never_taken_for_ours(tmp_path: Path) -> None:
    robot_log = tmp_path / "robot-runs.jsonl"
    with simulators(EXAMPLES / "paper_cell.toml", None, SPEED, tmp_path,
                    robot_args=("--log", str(robot_log))) as ports:
        journal = tmp_path / "journal.sqlite"
        cell = wired_cell_file(tmp_path / "cell.toml", ports, journal)
        rc, _ = finish(start_run(cell, SPEED, tmp_path / "run1.log"))
        assert rc == 0, (tmp_path / "run1.log").read_text()[-3000:]
        n_first = len(programs_run(robot_log))
        regs = _registers(ports["modbus"])
        held_seq, ack, status = regs[0], regs[4], regs[5]
        assert held_seq == ack and status == 2, regs  # the last command: taken and done
        seq = held_seq % 65535 + 1  # the one the scan would choose next
        task = _crashed_before_the_write(cell, seq)
        p = start_run(cell, SPEED, tmp_path / "run2.log", "--json")
        rc, out = finish(p)
        assert rc == 0, (tmp_path / "run2.log").read_text()[-3000:]
    result = json.loads(out)
    check_shift(result, cell)
    c = load_cell(cell)
    runs = Counter((r["job"], r["program"]) for r in programs_run(robot_log)[n_first:]
                   if r.get("status") == "done" and r["program"] != 99)
    done = Counter((j["job"], c.tasks[e["task"]].robot.program) for j in result["jobs"]
                   for e in j["timeline"] if e["agent"] == "robot" and e["outcome"] == "done")
    # every robot task the second shift counts done ran on the robot, the first included
    assert runs == done, (task, runs, done)
    assert runs[(c.shift[0], c.tasks[task].robot.program)] == 1
    first_job = result["jobs"][0]["timeline"]
    robot_first = [e for e in first_job if e["task"] == task and e["outcome"] == "done"]
    assert len(robot_first) == 1 and robot_first[0]["agent"] == "robot"
