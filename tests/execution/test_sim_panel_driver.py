"""`cellctl sim` runs the panel driver's logic (DESIGN §7.2, §8): the simulated human presses
keys on sim_bus's panel node, the real driver decodes the frames (implicit tasks, duplicates,
unknown tasks) and the cell chart's answers go back to the node as reply frames.

The direct injection of presses this replaced could show none of it: a press without a task
stayed without one, a bounced or bad frame could not happen, and no reply frame existed.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from cellctl.runtime.sim.simulate import fixed_planner, simulate
from drivers.panel_codec import ButtonCommand, ReplyResult

DONE, DELEGATE, REASSIGN = (int(c) for c in (ButtonCommand.DONE, ButtonCommand.DELEGATE,
                                             ButtonCommand.REASSIGN))


def _planner(paper_cell, paper_j1, plan_of):
    j2 = plan_of(paper_cell, "J2", [["T3"], ["T1", "T2"]], [["T4"], ["T5", "T6"]])
    return fixed_planner({"J1": paper_j1, "J2": j2})


def _number(cell, task):
    return cell.tasks[task].number


def test_every_press_is_a_frame_and_every_message_gets_its_reply_frame(
        paper_cell, paper_j1, plan_of, examples):
    """delegate_reassign with the paper's plan (test_sim_messages works it out by hand): in
    J1 the human ends T7 and T8, delegates T5, reassigns T2, ends T9 and then T2 — six button
    frames with rolling sequence numbers 0-5, each answered accepted on the node."""
    from cellctl.core.scenario import load_scenario

    sc = load_scenario(examples / "scenarios" / "delegate_reassign.toml", paper_cell)
    run = simulate(paper_cell, sc, planner=_planner(paper_cell, paper_j1, plan_of))
    panel = run.world.human_panel
    n = {t: _number(paper_cell, t) for t in ("T7", "T8", "T5", "T2", "T9")}
    got = [(r.command, r.task, r.seq, r.result) for r in panel.node.replies[:6]]
    assert got == [(DONE, n["T7"], 0, 0), (DONE, n["T8"], 1, 0), (DELEGATE, n["T5"], 2, 0),
                   (REASSIGN, n["T2"], 3, 0), (DONE, n["T9"], 4, 0), (DONE, n["T2"], 5, 0)]
    c = panel.driver.counters
    # one reply frame per press, none left to time out, nothing refused by the driver
    assert c["presses"] == c["replies"] == len(panel.node.replies) == panel.node.seq
    assert c["unanswered"] == c["duplicates"] == c["unknown_task"] == 0
    assert c["panel_lost"] == 0 and c["boot_ups"] == 1
    assert all(r.result == ReplyResult.ACCEPTED for r in panel.node.replies)


def test_bounced_and_unknown_frames_are_refused_by_the_driver_and_change_nothing(
        paper_cell, paper_j1, plan_of, examples):
    """After every key press the key bounces (the same frame again, the same sequence
    number) and a second key sends a task number the cell does not have (999): the driver
    answers DUPLICATE and UNKNOWN_TASK on the node, the charts never see either, and the
    shift is the undisturbed one."""
    from cellctl.core.scenario import load_scenario

    sc = load_scenario(examples / "scenarios" / "delegate_reassign.toml", paper_cell)
    calm = simulate(paper_cell, sc, planner=_planner(paper_cell, paper_j1, plan_of))
    pressed: list = []

    def bouncing(runner) -> None:
        panel = runner.world.human_panel
        press = panel.press

        def press_and_bounce(message, task):
            b = press(message, task)
            pressed.append(b)
            panel.node.send_button(b)  # the same frame again: a key bounce
            panel.node.press(ButtonCommand.DONE, 999)  # a task the cell does not know
            panel.held.advance(panel.held.clock())
            return b

        panel.press = press_and_bounce

    run = simulate(paper_cell, sc, planner=_planner(paper_cell, paper_j1, plan_of),
                   attach=bouncing)
    assert run.result == calm.result
    replies = run.world.human_panel.node.replies
    assert len(pressed) == len(calm.world.human_panel.node.replies) > 0
    for b in pressed:
        mine = [r for r in replies if r.seq == b.seq and r.command == b.command
                and r.task == b.task]
        assert sorted(r.result for r in mine) == [ReplyResult.ACCEPTED, ReplyResult.DUPLICATE]
    unknown = [r for r in replies if r.task == 999]
    assert len(unknown) == len(pressed)
    assert all(r.result == ReplyResult.UNKNOWN_TASK for r in unknown)
    c = run.world.human_panel.driver.counters
    assert c["duplicates"] == c["unknown_task"] == len(pressed)
    refused = [r for r in run.world.records if r["kind"] == "reply" and not r["accepted"]]
    assert len(refused) == 2 * len(pressed)


def test_cellctl_sim_takes_an_implicit_task_from_the_panel_driver(tmp_path: Path) -> None:
    """A scenario press that names no task is a button frame with task 0: the driver takes
    the human's current task for DELEGATE and the robot's for REASSIGN (DESIGN §7.2). With
    the paper's plan the human starts T5 at 50 s and the robot T2 later in level 2: 1 s
    after each start the operator presses without a task, and `cellctl sim --json` shows the
    messages naming T5 and T2 (direct injection left them without a task)."""
    examples = Path(__file__).resolve().parents[2] / "examples"
    sc = tmp_path / "implicit.toml"
    sc.write_text("""seed = 3
[[events]]
job = "J1"
when = { on_start = "T5" }
delay = 1.0
source = "human"
message = "delegate"

[[events]]
job = "J1"
when = { on_start = "T2" }
delay = 1.0
source = "human"
message = "reassign"

[plans.J1]
human = [["T7", "T8", "T5"], ["T9"]]
robot = [["T3", "T4", "T6"], ["T1", "T2"]]
""")
    r = subprocess.run([sys.executable, "-m", "cellctl", "sim", str(examples / "paper_cell.toml"),
                        "--scenario", str(sc), "--json"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    j1 = json.loads(r.stdout)["jobs"][0]
    started = {(e["agent"], e["task"]): e["start"] for e in reversed(j1["timeline"])}
    msgs = [(m["message"], m["task"], m["result"], m["time"]) for m in j1["messages"]]
    assert msgs == [("delegate", "T5", "accepted", started[("human", "T5")] + 1.0),
                    ("reassign", "T2", "accepted", started[("robot", "T2")] + 1.0)]
    t5 = [e for e in j1["timeline"] if e["task"] == "T5"]
    assert [e["agent"] for e in t5] == ["human", "robot"]  # delegated in hand: the robot did it
