"""`cellctl sim` runs the real robot driver against the one simulated robot (issue 9 item 5):
the virtual-time world's robot is sim_bus's program model behind `LocalRobot`, so the
handshake of DESIGN §7.1 — write order, one write per command, withdrawal, fault kinds — is
what runs, and the timeline and the model's own record of its runs agree.

Checked against the register table (129–131 in one request, then 128 alone; CMD_SEQ 1, 2, …)
and against the timeline's robot entries, never against the world's code.
"""

from __future__ import annotations

from cellctl.runtime.sim.simulate import fixed_planner, simulate
from drivers import ur_registers as ur


def _commands(writes: list[tuple[int, list[int]]]) -> list[list[int]]:
    """[seq, code, program, job] per command; each must be 129–131 then 128 alone."""
    out = []
    for (a1, v1), (a2, v2) in zip(writes[::2], writes[1::2], strict=True):
        assert (a1, len(v1), a2, len(v2)) == (ur.CMD_CODE, 3, ur.CMD_SEQ, 1), writes
        out.append([v2[0], *v1])
    return out


def test_every_robot_task_of_the_shift_is_one_command_on_the_registers(paper_cell, paper_j1,
                                                                        plan_of):
    j2 = plan_of(paper_cell, "J2", [["T3"], ["T1", "T2"]], [["T4"], ["T5", "T6"]])
    run = simulate(paper_cell, planner=fixed_planner({"J1": paper_j1, "J2": j2}))
    assert run.ok and run.world is not None
    cmds = _commands(run.world.driver.writes)
    robot = [(e["task"], pos) for pos, job in enumerate(run.result["jobs"], 1)
             for e in sorted(job["timeline"], key=lambda e: e["start"])
             if e["agent"] == "robot"]
    want = [[i, int(ur.Command.EXECUTE), paper_cell.tasks[t].robot.program
             or paper_cell.tasks[t].number, pos] for i, (t, pos) in enumerate(robot, 1)]
    assert cmds == want
    # the model ran each once, done, in that order
    runs = run.world.program.runs
    assert [(r["seq"], r["program"], r["status"]) for r in runs] == \
        [(c[0], c[2], "done") for c in want]


def test_an_emergency_stop_withdraws_nothing_runs_twice_and_the_task_is_redone(
        paper_cell, paper_j1, plan_of, scenario_of):
    sc = scenario_of({"events": [{"job": "J1", "when": {"at": 5.0}, "source": "robot",
                                  "message": "emergency_stop", "clears": 4.0}]})
    j2 = plan_of(paper_cell, "J2", [["T3"], ["T1", "T2"]], [["T4"], ["T5", "T6"]])
    run = simulate(paper_cell, sc, planner=fixed_planner({"J1": paper_j1, "J2": j2}))
    assert run.ok and run.world is not None
    cmds = _commands(run.world.driver.writes)
    t3 = paper_cell.tasks["T3"].robot.program or paper_cell.tasks["T3"].number
    home = int((paper_cell.robot or {}).get("home_program", 99))
    # T3, then (after the release, power on, brakes, play) home once, then T3 again
    assert [c[1:3] for c in cmds[:3]] == [[ur.Command.EXECUTE, t3], [ur.Command.HOME, home],
                                          [ur.Command.EXECUTE, t3]]
    seqs = [c[0] for c in cmds]
    assert seqs == list(range(1, len(cmds) + 1))  # each command written once
    statuses = [(r["program"], r["status"]) for r in run.world.program.runs[:3]]
    assert statuses == [(t3, "aborted"), (home, "done"), (t3, "done")]
    kinds = [r["fault"] for r in run.world.records if r["kind"] == "robot_fault"]
    assert kinds[0] == "emergency_stop"  # from the registers and the Dashboard, not guessed


def test_a_pendant_clear_is_not_the_end_of_a_protective_stop_play_is(paper_cell, paper_j1,
                                                                     plan_of, scenario_of):
    """The program stays PAUSED after the stop clears until `play`: the kinds the driver
    reports go protective_stop -> paused, and the task is kept (one command, done)."""
    sc = scenario_of({"events": [{"job": "J1", "when": {"at": 5.0}, "source": "robot",
                                  "message": "protective_stop", "clears": 3.0}]})
    j2 = plan_of(paper_cell, "J2", [["T3"], ["T1", "T2"]], [["T4"], ["T5", "T6"]])
    run = simulate(paper_cell, sc, planner=fixed_planner({"J1": paper_j1, "J2": j2}))
    assert run.ok and run.world is not None
    kinds = [r["fault"] for r in run.world.records if r["kind"] == "robot_fault"]
    assert kinds[0] == "protective_stop" and "paused" in kinds
    assert "emergency_stop" not in kinds and "program_stopped" not in kinds
    first = run.world.program.runs[0]
    assert (first["seq"], first["status"]) == (1, "done")
