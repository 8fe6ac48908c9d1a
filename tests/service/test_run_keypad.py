"""`cellctl run` with a stock keypad (DESIGN §7.2 "Profiles") end to end: every part its own
process over loopback — sim-bus, sim-robot, `sim-panel --profile keypad` (canopen's LocalNode
from the keypad's EDS, the person reading the operator screen) and the controller serving the
screen. The keypad is set up over SDO from its EDS (it sends no heartbeat before), the shift
does every task once and every message of the scenario is answered."""

from __future__ import annotations

import json
import socket
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from cellrun import EXAMPLES, check_shift, finish, start_run  # noqa: E402
from wired import wired_cell_file  # noqa: E402

from cellctl.runtime.service.journal import read_journal  # noqa: E402
from cellctl.runtime.sim.buscell import simulators  # noqa: E402

SPEED = 20.0
EDS = Path(__file__).resolve().parents[2] / "drivers" / "keypad.eds"
pytestmark = pytest.mark.timeout(400)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def keypad_cell(tmp: Path, ports: dict, journal: Path, screen_port: int) -> Path:
    cell = wired_cell_file(tmp / "cell.toml", ports, journal)
    text = cell.read_text().replace("heartbeat_timeout_ms = 1000\n", f"""heartbeat_timeout_ms = 1000
profile = "keypad"
eds = "{EDS}"

[panel.keys]
done = 1
delegate = 2
reassign = 3
next_task = 4
prev_task = 5
""")
    cell.write_text(text + f"""
[screen]
bind = "127.0.0.1"
port = {screen_port}
""")
    return cell


def test_a_shift_with_a_stock_keypad_set_up_over_sdo(tmp_path: Path) -> None:
    screen = free_port()
    scenario = Path(__file__).with_name("keypad_messages.toml")
    with simulators(EXAMPLES / "paper_cell.toml", scenario, SPEED, tmp_path,
                    panel_args=("--profile", "keypad", "--screen",
                                f"http://127.0.0.1:{screen}")) as ports:
        journal = tmp_path / "journal.sqlite"
        cell = keypad_cell(tmp_path, ports, journal, screen)
        rc, out = finish(start_run(cell, SPEED, tmp_path / "run.log", "--json"))
        assert rc == 0, (tmp_path / "run.log").read_text()[-4000:]
    result = json.loads(out)
    check_shift(result, cell)
    _, recs = read_journal(journal)
    # the keypad set up over SDO from its EDS, every step read back good
    setup = [r for r in recs if r["kind"] == "panel_setup"]
    assert setup and setup[0]["ok"], setup
    steps = [s["step"] for s in setup[0]["steps"]]
    assert steps[-2:] == ["0x1016:1", "0x1017:0"] and any("TxPDO1" in s for s in steps)
    assert any("RxPDO1" in s for s in steps)
    # the keypad said nothing before 0x1017 was written: the set-up came before it was online
    first_online = next(i for i, r in enumerate(recs) if r["kind"] == "panel_online")
    assert recs.index(setup[0]) <= first_online + 1
    # every message of the scenario answered: the delegate of T5 and the reassign of T2
    msgs = [(r["message"], r["task"], r["accepted"]) for r in recs if r["kind"] == "reply"
            and r["message"] in ("delegate", "reassign")]
    assert ("delegate", "T5", True) in msgs and ("reassign", "T2", True) in msgs, msgs
    j1 = result["jobs"][0]["timeline"]
    assert next(e["agent"] for e in j1 if e["task"] == "T5" and e["outcome"] == "done") \
        == "robot"  # DELEGATE named the task chosen with next_task, not the one in hand
    assert next(e["agent"] for e in j1 if e["task"] == "T2" and e["outcome"] == "done") \
        == "human"
