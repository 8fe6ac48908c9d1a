"""Messages and robot failures on the simulated cell (DESIGN §3.5, §5), end to end.

Each case runs the charts on the virtual-time world with the paper's plan (built by hand) or a
small cell, and checks the timeline and the answers against what was worked out by hand.
"""

from __future__ import annotations

import pytest

from cellctl.core.cellfile import parse_cell
from cellctl.core.scenario import load_scenario
from cellctl.runtime.sim.simulate import fixed_planner, simulate
from sim_bus.ur_states import OPERATOR_STEP_S, STATE_DELAY_S


def _entries(job, task=None, agent=None):
    return [e for e in job["timeline"]
            if (task is None or e["task"] == task) and (agent is None or e["agent"] == agent)]


def _j1(paper_cell, paper_j1, plan_of, scenario):
    j2 = plan_of(paper_cell, "J2", [["T3"], ["T1", "T2"]], [["T4"], ["T5", "T6"]])
    run = simulate(paper_cell, scenario, planner=fixed_planner({"J1": paper_j1, "J2": j2}))
    return run, run.result["jobs"][0]


def test_paper_delegate_and_reassign(paper_cell, paper_j1, plan_of, examples):
    """examples/scenarios/delegate_reassign.toml with the paper's plan.

    T8 ends at 50 s; the operator delegates T5, which joins the robot's level 1 (robot idle
    since 49 s): robot T5 50-75 s. Level 2 from 75 s: human T9 75-100, robot T1 75-87, T2 from
    87; 1 s later (88 s) the operator reassigns T2: aborted at 88, the robot homes (5 s), and
    the human does T2 after T9 (front of the level, after the task in hand): 100-115 s.
    """
    sc = load_scenario(examples / "scenarios" / "delegate_reassign.toml", paper_cell)
    run, j1 = _j1(paper_cell, paper_j1, plan_of, sc)
    (t5,) = _entries(j1, "T5")
    assert (t5["agent"], t5["level"], t5["start"], t5["end"]) == ("robot", 1, 50.0, 75.0)
    t2 = _entries(j1, "T2")
    assert [(e["agent"], e["outcome"]) for e in t2] == [("robot", "aborted"), ("human", "done")]
    assert (t2[0]["start"], t2[0]["end"]) == (87.0, 88.0)
    (home,) = _entries(j1, "home")
    assert home["agent"] == "robot" and home["outcome"] == "home"
    assert home["start"] >= t2[0]["end"] and home["end"] - home["start"] == pytest.approx(5.0)
    assert (t2[1]["start"], t2[1]["end"]) == (100.0, 115.0)
    msgs = [(m["source"], m["message"], m["task"], m["result"], m["time"])
            for m in j1["messages"]]
    assert msgs == [("human", "delegate", "T5", "accepted", 50.0),
                    ("human", "reassign", "T2", "accepted", 88.0)]
    assert j1["makespan"] == pytest.approx(115.0)
    # the human lifted no weight in J1: J2 is planned from K0 = 0
    assert j1["metrics"]["weight"] == 0.0
    assert run.plans_state[1][1].get("weight").k0 == 0.0


def test_refused_messages_are_answered_with_a_reason(paper_cell, paper_j1, plan_of,
                                                     scenario_of):
    sc = scenario_of({"events": [
        {"job": "J1", "when": {"at": 1.0}, "source": "human", "message": "delegate",
         "task": "T8"},  # the robot is not able
        {"job": "J1", "when": {"at": 2.0}, "source": "human", "message": "reassign",
         "task": "T7"},  # the human's own task
        {"job": "J1", "when": {"after_done": "T3"}, "delay": 1.0, "source": "human",
         "message": "reassign", "task": "T3"},  # finished
    ]})
    _, j1 = _j1(paper_cell, paper_j1, plan_of, sc)
    got = [(m["message"], m["task"], m["result"], m["code"]) for m in j1["messages"]]
    assert got == [("delegate", "T8", "refused", 2), ("reassign", "T7", "refused", 3),
                   ("reassign", "T3", "refused", 3)]
    assert all(m["reason"] for m in j1["messages"])
    assert j1["makespan"] == pytest.approx(85.0)  # nothing changed


def test_robot_failure_is_delegated_to_the_human(paper_cell, paper_j1, plan_of, scenario_of):
    """The robot fails T3 2 s in: T3 goes to the front of the human's level 1 (after T7, in
    hand), the robot homes (2-7 s) and goes on with T4, T6."""
    sc = scenario_of({"events": [{"job": "J1", "when": {"on_start": "T3"}, "delay": 2.0,
                                  "source": "robot", "message": "fail", "task": "T3"}]})
    run, j1 = _j1(paper_cell, paper_j1, plan_of, sc)
    t3 = _entries(j1, "T3")
    assert [(e["agent"], e["outcome"]) for e in t3] == [("robot", "failed"), ("human", "done")]
    assert t3[0]["end"] == 2.0
    assert (t3[1]["start"], t3[1]["end"]) == (25.0, 40.0)
    (home,) = _entries(j1, "home")
    assert home["start"] == pytest.approx(2.0, abs=0.02) and home["outcome"] == "home"
    (t4,) = _entries(j1, "T4")
    assert t4["agent"] == "robot" and t4["start"] >= home["end"]
    (m,) = j1["messages"]
    assert (m["source"], m["message"], m["task"], m["result"]) == ("robot", "delegate", "T3",
                                                                  "accepted")
    assert run.ok


def test_robot_failure_on_a_task_the_human_cannot_do_faults_the_cell(small_cell, plan_of,
                                                                      scenario_of):
    plan = plan_of(small_cell, "J", [["H1"], ["B"]], [["A", "R1"], []])
    sc = scenario_of({"events": [{"job": "J", "when": {"on_start": "R1"}, "delay": 1.0,
                                  "source": "robot", "message": "fail", "task": "R1"}]},
                     small_cell)
    run = simulate(small_cell, sc, planner=fixed_planner({"J": plan}))
    assert not run.ok
    reason = run.result["shift"]["fault"]
    assert "R1" in reason and "human is not able" in reason
    (job,) = run.result["jobs"]
    assert job["fault"] == reason
    (r1,) = _entries(job, "R1")
    assert (r1["outcome"], r1["start"], r1["end"]) == ("failed", 10.0, 11.0)
    (m,) = job["messages"]
    assert (m["message"], m["result"], m["code"]) == ("delegate", "refused", 2)


def test_robot_timeout_default_is_twice_nominal_plus_5s(paper_cell, paper_j1, plan_of,
                                                        scenario_of):
    """T3 really takes 100 s: aborted at 2 * 12 + 5 = 29 s and delegated to the human."""
    sc = scenario_of({"robot": {"durations": {"T3": 100.0}}})
    _, j1 = _j1(paper_cell, paper_j1, plan_of, sc)
    t3 = _entries(j1, "T3")
    assert [(e["agent"], e["outcome"]) for e in t3] == [("robot", "aborted"), ("human", "done")]
    assert t3[0]["end"] == pytest.approx(29.0)
    (m,) = j1["messages"]
    assert m["source"] == "robot" and m["result"] == "accepted" and "timeout" in m["reason"]
    # no home entry for the aborted T3 before the delegate's home
    homes = _entries(j1, "home")
    assert len(homes) == 1 and homes[0]["start"] >= 29.0


def test_robot_timeout_is_configurable(plan_of, scenario_of, small_cell_data):
    data = {**small_cell_data, "robot": {"timeout_factor": 1.0, "timeout_margin_s": 1.0}}
    cell = parse_cell(data)
    plan = plan_of(cell, "J", [["H1"], ["B"]], [["A", "R1"], []])
    sc = scenario_of({"robot": {"durations": {"A": 30.0}}}, cell)
    run = simulate(cell, sc, planner=fixed_planner({"J": plan}))
    (job,) = run.result["jobs"]
    a = _entries(job, "A")
    assert a[0]["outcome"] == "aborted" and a[0]["end"] == pytest.approx(11.0)  # 1 * 10 + 1
    assert a[1]["agent"] == "human" and a[1]["outcome"] == "done"


def test_protective_stop_pauses_the_task_and_its_timeout(paper_cell, paper_j1, plan_of,
                                                         scenario_of):
    """A 20 s protective stop 5 s into T3: T3 ends 32 s + the play at the pendant (not a
    timeout at 29 s). The robot is the one simulated UR10e (DESIGN §7.1): the program stays
    PAUSED until `play`; the person at the pendant clears the stop at 25 s (`clears`), presses
    play a step later (OPERATOR_STEP_S) and the program plays STATE_DELAY_S after that — so
    T3's last 7 s run from 25 + step + delay."""
    sc = scenario_of({"events": [{"job": "J1", "when": {"at": 5.0}, "source": "robot",
                                  "message": "protective_stop", "clears": 20.0}]})
    _, j1 = _j1(paper_cell, paper_j1, plan_of, sc)
    (t3,) = _entries(j1, "T3")
    resumed = 25.0 + OPERATOR_STEP_S + STATE_DELAY_S
    assert (t3["outcome"], t3["end"]) == ("done", pytest.approx(resumed + 7.0))
    assert j1["messages"] == []


def test_emergency_stop_interrupts_the_task_which_is_redone_after_homing(
        paper_cell, paper_j1, plan_of, scenario_of):
    sc = scenario_of({"events": [{"job": "J1", "when": {"at": 5.0}, "source": "robot",
                                  "message": "emergency_stop", "clears": 4.0}]})
    run, j1 = _j1(paper_cell, paper_j1, plan_of, sc)
    t3 = _entries(j1, "T3")
    assert [(e["agent"], e["outcome"]) for e in t3] == [("robot", "aborted"), ("robot", "done")]
    assert t3[0]["end"] == 5.0
    (home,) = _entries(j1, "home")  # once: the restart's ABORTED is the same lost task
    # released at 9 s; the person powers on, releases the brakes and plays, a step apart,
    # each landing STATE_DELAY_S later: the robot homes once the program plays again
    assert home["start"] == pytest.approx(9.0 + 3 * OPERATOR_STEP_S + STATE_DELAY_S)
    assert t3[1]["start"] >= home["end"]
    assert run.ok


def test_a_stop_that_never_clears_ends_the_shift_in_fault(paper_cell, paper_j1, plan_of,
                                                          scenario_of):
    sc = scenario_of({"events": [{"job": "J1", "when": {"at": 5.0}, "source": "robot",
                                  "message": "emergency_stop"}]})
    run, _ = _j1(paper_cell, paper_j1, plan_of, sc)
    assert not run.ok and "stalled" in run.result["shift"]["fault"]


def test_delegate_of_the_task_in_hand(paper_cell, paper_j1, plan_of, scenario_of):
    """The operator gives T5 up 3 s into it (50 s + 3): the robot does it, the human's entry
    for T5 is aborted."""
    sc = scenario_of({"events": [{"job": "J1", "when": {"on_start": "T5"}, "delay": 3.0,
                                  "source": "human", "message": "delegate"}]})
    _, j1 = _j1(paper_cell, paper_j1, plan_of, sc)
    t5 = _entries(j1, "T5")
    assert [(e["agent"], e["outcome"]) for e in t5] == [("human", "aborted"), ("robot", "done")]
    assert (t5[0]["start"], t5[0]["end"]) == (50.0, 53.0)
    assert t5[1]["start"] >= 53.0
    assert j1["metrics"]["weight"] == 0.0  # the human did not finish any weight task


def test_a_reassigned_task_waits_for_its_predecessor(small_cell, plan_of, scenario_of):
    """B (after A) is reassigned at 1 s while the robot does A (0-10 s). The human ends H1 at
    2 s and is idle, but may start B only once A is done: B 10-16 s (its nominal 6 s)."""
    plan = plan_of(small_cell, "J", [["H1"], []], [["A", "R1"], ["B"]])
    sc = scenario_of({"human": {"durations": {"H1": 2.0}},
                      "events": [{"job": "J", "when": {"at": 1.0}, "source": "human",
                                  "message": "reassign", "task": "B"}]}, small_cell)
    run = simulate(small_cell, sc, planner=fixed_planner({"J": plan}))
    (job,) = run.result["jobs"]
    (b,) = _entries(job, "B")
    (a,) = _entries(job, "A")
    assert (a["agent"], a["end"]) == ("robot", 10.0)
    assert (b["agent"], b["level"], b["start"], b["end"]) == ("human", 1, 10.0, 16.0)
    assert job["makespan"] == pytest.approx(18.0)  # R1 10-18 s; level 2 is left empty
    (m,) = job["messages"]
    assert (m["message"], m["task"], m["result"]) == ("reassign", "B", "accepted")


def test_robot_timeout_on_a_task_the_human_cannot_do_faults_the_cell(small_cell, plan_of,
                                                                     scenario_of):
    """R1 (robot only, 8 s nominal) really takes 60 s: aborted at 2 * 8 + 5 = 21 s after its
    start at 10 s, delegated, refused (the human is not able): the cell in fault, why said."""
    plan = plan_of(small_cell, "J", [["H1"], ["B"]], [["A", "R1"], []])
    sc = scenario_of({"robot": {"durations": {"R1": 60.0}}}, small_cell)
    run = simulate(small_cell, sc, planner=fixed_planner({"J": plan}))
    assert not run.ok
    fault = run.result["shift"]["fault"]
    assert "R1" in fault and "timeout" in fault and "human is not able" in fault
    (job,) = run.result["jobs"]
    (r1,) = _entries(job, "R1")
    assert (r1["outcome"], r1["start"], r1["end"]) == ("aborted", 10.0, pytest.approx(31.0))
    (m,) = job["messages"]
    assert (m["source"], m["message"], m["result"], m["code"]) == ("robot", "delegate",
                                                                  "refused", 2)
