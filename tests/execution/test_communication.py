"""Communication (Alg. 3, DESIGN §3.5): every message, accepted and refused, with its code."""

from __future__ import annotations

from cellctl.core.model import Agent
from cellctl.core.scheduler.communication import communicate, handle
from cellctl.core.scheduler.dynamic import ScanInputs, step
from cellctl.core.scheduler.execution import (
    AbortRobot,
    Answer,
    Execution,
    Fault,
    HomeRobot,
    Message,
    ReplyCode,
    Withdraw,
    context,
)
from cellctl.core.scheduler.schedule import from_lists

H, R = Agent.HUMAN, Agent.ROBOT


def _j1_start():
    """J1, paper plan, 10 s in: the human on T7, the robot on T3."""
    return Execution(schedule=from_lists([["T8", "T5"], ["T9"]], [["T4", "T6"], ["T1", "T2"]]),
                     human="T7", robot="T3")


def _answer(actions) -> Answer:
    answers = [a for a in actions if isinstance(a, Answer)]
    assert len(answers) == 1
    return answers[0]


def test_done_of_the_task_in_hand_is_accepted(paper_cell):
    ex, acts = handle(_j1_start(), context(paper_cell, "J1"), Message(H, "done", None))
    assert _answer(acts).code is ReplyCode.ACCEPTED and _answer(acts).task == "T7"
    assert ex.human is None and "T7" in ex.finished


def test_done_refusals(paper_cell):
    ctx = context(paper_cell, "J1")
    ex = _j1_start()
    cases = {
        "T8": ReplyCode.NOT_ALLOWED_NOW,  # not the task in hand
        "T42": ReplyCode.UNKNOWN_TASK,  # not a task at all
    }
    for task, code in cases.items():
        new, acts = handle(ex, ctx, Message(H, "done", task))
        assert _answer(acts).code is code and new == ex
        assert _answer(acts).reason
    idle = Execution(schedule=ex.schedule, human=None, robot="T3")
    _, acts = handle(idle, ctx, Message(H, "done", None))
    assert _answer(acts).code is ReplyCode.NOT_ALLOWED_NOW
    assert "no task in hand" in _answer(acts).reason


def test_delegate_a_waiting_task_joins_the_robots_current_level(paper_cell):
    ctx = context(paper_cell, "J1")
    ex, acts = handle(_j1_start(), ctx, Message(H, "delegate", "T5"))
    assert _answer(acts).code is ReplyCode.ACCEPTED
    assert ex.schedule.level(H, 0) == ("T8",)
    assert ex.schedule.level(R, 0) == ("T4", "T6", "T5")
    assert ex.human == "T7"  # the task in hand is not touched


def test_delegate_the_task_in_hand_withdraws_it_from_the_human(paper_cell):
    ctx = context(paper_cell, "J1")
    ex = Execution(schedule=from_lists([["T7", "T8"], ["T9"]], [["T4", "T6"], ["T1", "T2"]]),
                   human="T5", robot="T3")
    new, acts = handle(ex, ctx, Message(H, "delegate", None))  # implicit: the task in hand
    assert _answer(acts).code is ReplyCode.ACCEPTED and _answer(acts).task == "T5"
    assert Withdraw("T5") in acts
    assert new.human is None and new.schedule.level(R, 0)[-1] == "T5"


def test_delegate_refusals(paper_cell):
    ctx = context(paper_cell, "J2")  # J2 has no T7-T9
    ex = Execution(schedule=from_lists([["T5"], ["T6"]], [["T4"], ["T1", "T2"]]),
                   human="T3", finished=frozenset())
    cases = [
        ("T42", ReplyCode.UNKNOWN_TASK, "is not a task"),
        ("T7", ReplyCode.UNKNOWN_TASK, "not a task of job J2"),
        ("T4", ReplyCode.NOT_ALLOWED_NOW, "not in the human's schedule"),
    ]
    for task, code, words in cases:
        new, acts = handle(ex, ctx, Message(H, "delegate", task))
        assert _answer(acts).code is code, task
        assert words in _answer(acts).reason, _answer(acts).reason
        assert new == ex
    done = Execution(schedule=ex.schedule, human="T3", finished=frozenset({"T4"}))
    _, acts = handle(done, ctx, Message(H, "delegate", "T4"))
    assert _answer(acts).code is ReplyCode.NOT_ALLOWED_NOW and "finished" in _answer(acts).reason


def test_delegate_to_a_robot_not_able_is_refused(paper_cell):
    ctx = context(paper_cell, "J1")
    new, acts = handle(_j1_start(), ctx, Message(H, "delegate", "T8"))
    assert _answer(acts).code is ReplyCode.AGENT_NOT_ABLE
    assert "robot is not able" in _answer(acts).reason
    assert new == _j1_start()


def test_delegate_that_would_break_a_precedence_is_refused(paper_cell):
    """T1 needs T3 and T4; T4 waits behind T1 in the human's level 1: T1 cannot run first."""
    ctx = context(paper_cell, "J2")
    ex = Execution(schedule=from_lists([["T1", "T4"], []], [["T5"], ["T2"]]), human="T3",
                   robot="T6")
    # Delegating T1 puts it at the end of the robot's level 1 - fine, T4 will be done by then.
    ok, acts = handle(ex, ctx, Message(H, "delegate", "T1"))
    assert _answer(acts).code is ReplyCode.ACCEPTED
    # But reassigning T2 (robot, level 2) to the front of the human's level 1 would make the
    # human wait for T4, which is behind T2 in the human's own queue: refused.
    _, acts = handle(ex, ctx, Message(H, "reassign", "T2"))
    assert _answer(acts).code is ReplyCode.NOT_ALLOWED_NOW
    assert "waiting for T4" in _answer(acts).reason


def test_reassign_the_robots_task_in_hand_aborts_and_homes(paper_cell):
    ctx = context(paper_cell, "J1")
    new, acts = handle(_j1_start(), ctx, Message(H, "reassign", None))  # implicit: T_R
    assert _answer(acts).code is ReplyCode.ACCEPTED and _answer(acts).task == "T3"
    assert AbortRobot("T3", "reassign") in acts and HomeRobot("reassign") in acts
    assert new.robot is None
    assert new.schedule.level(H, 0) == ("T3", "T8", "T5")  # the front of the human's level


def test_reassign_a_waiting_robot_task(paper_cell):
    ctx = context(paper_cell, "J1")
    new, acts = handle(_j1_start(), ctx, Message(H, "reassign", "T6"))
    assert _answer(acts).code is ReplyCode.ACCEPTED
    assert not any(isinstance(a, AbortRobot) for a in acts)
    assert new.robot == "T3" and new.schedule.level(R, 0) == ("T4",)
    assert new.schedule.level(H, 0)[0] == "T6"


def test_reassign_refusals(paper_cell, small_cell):
    ctx = context(paper_cell, "J1")
    ex = _j1_start()
    for task, code, words in [("T8", ReplyCode.NOT_ALLOWED_NOW, "not in the robot's schedule"),
                              ("T7", ReplyCode.NOT_ALLOWED_NOW, "not in the robot's schedule"),
                              ("X", ReplyCode.UNKNOWN_TASK, "not a task")]:
        new, acts = handle(ex, ctx, Message(H, "reassign", task))
        assert _answer(acts).code is code and words in _answer(acts).reason, task
        assert new == ex
    fin = Execution(schedule=ex.schedule, human="T7", robot="T4", finished=frozenset({"T3"}))
    _, acts = handle(fin, ctx, Message(H, "reassign", "T3"))
    assert _answer(acts).code is ReplyCode.NOT_ALLOWED_NOW and "finished" in _answer(acts).reason
    # the human is not able to do R1
    sctx = context(small_cell, "J")
    sx = Execution(schedule=from_lists([["H1"], ["B"]], [["A"], []]), robot="R1")
    _, acts = handle(sx, sctx, Message(H, "reassign", "R1"))
    assert _answer(acts).code is ReplyCode.AGENT_NOT_ABLE
    assert "human is not able" in _answer(acts).reason


def test_robot_delegate_goes_to_the_front_of_the_humans_level_and_the_robot_homes(paper_cell):
    ctx = context(paper_cell, "J1")
    new, acts = handle(_j1_start(), ctx, Message(R, "delegate", "T3", why="fault code 1"))
    assert _answer(acts).code is ReplyCode.ACCEPTED
    assert HomeRobot("delegate") in acts
    assert new.robot is None and new.schedule.level(H, 0)[0] == "T3"


def test_robot_delegate_of_a_task_the_human_cannot_do_is_a_fault(small_cell):
    ctx = context(small_cell, "J")
    ex = Execution(schedule=from_lists([["H1"], ["B"]], [["A"], []]), robot="R1")
    new, acts = handle(ex, ctx, Message(R, "delegate", "R1", why="timeout"))
    faults = [a for a in acts if isinstance(a, Fault)]
    assert _answer(acts).code is ReplyCode.AGENT_NOT_ABLE
    assert len(faults) == 1 and "R1" in faults[0].reason and "timeout" in faults[0].reason
    assert "human is not able" in faults[0].reason


def test_human_messages_are_handled_before_the_robots(paper_cell):
    """Same scan: the robot asks to delegate T3, the operator reassigns T3. The operator wins:
    the robot's message then finds T3 no longer in its hands and is refused."""
    ctx = context(paper_cell, "J1")
    msgs = [Message(R, "delegate", "T3", why="fault code 1"), Message(H, "reassign", "T3")]
    new, acts = communicate(_j1_start(), ctx, msgs)
    answers = [a for a in acts if isinstance(a, Answer)]
    assert [a.message.source for a in answers] == [H, R]
    assert answers[0].accepted and not answers[1].accepted
    assert new.schedule.level(H, 0).count("T3") == 1


def test_level_ends_only_when_both_agents_are_done(paper_cell):
    """The errata: `or`, not `and` — the robot being done does not end the level."""
    ctx = context(paper_cell, "J1")
    ex = Execution(schedule=from_lists([[], ["T9"]], [[], ["T1", "T2"]]), human="T5",
                   finished=frozenset({"T7", "T8", "T3", "T4", "T6"}))
    new, _ = step(ex, ctx, ScanInputs(), reschedule_on=False)
    assert new.level == 0 and new.robot is None
    new, acts = step(new, ctx, ScanInputs(messages=(Message(H, "done", "T5"),)),
                     reschedule_on=False)
    assert new.level == 1 and new.human == "T9" and new.robot == "T1"


# Every refusal of §3.5, one row each: who sends what about which task, the panel code, and
# words the reason must hold. State: J1 (paper plan) 30 s in — the human on T8 (T7 finished),
# T5 waiting; the robot on T4 (T3 finished), T6 waiting; level 2: T9 | T1, T2.
def _j1_at_30s():
    return Execution(schedule=from_lists([["T5"], ["T9"]], [["T6"], ["T1", "T2"]]),
                     human="T8", robot="T4", finished=frozenset({"T7", "T3"}))


REFUSALS = [
    # unknown task: not in the cell, or not in this job
    (H, "done", "T42", ReplyCode.UNKNOWN_TASK, "T42 is not a task"),
    (H, "delegate", "T42", ReplyCode.UNKNOWN_TASK, "T42 is not a task"),
    (H, "reassign", "T42", ReplyCode.UNKNOWN_TASK, "T42 is not a task"),
    (R, "delegate", "T42", ReplyCode.UNKNOWN_TASK, "T42 is not a task"),
    # task finished
    (H, "done", "T7", ReplyCode.NOT_ALLOWED_NOW, "T7 is already finished"),
    (H, "delegate", "T7", ReplyCode.NOT_ALLOWED_NOW, "T7 is already finished"),
    (H, "reassign", "T3", ReplyCode.NOT_ALLOWED_NOW, "T3 is already finished"),
    (R, "delegate", "T3", ReplyCode.NOT_ALLOWED_NOW, "T3 is already finished"),
    # task not in that agent's schedule (or not in its hands)
    (H, "done", "T5", ReplyCode.NOT_ALLOWED_NOW, "T5 is not the human's task in hand (T8)"),
    (H, "delegate", "T6", ReplyCode.NOT_ALLOWED_NOW, "T6 is not in the human's schedule"),
    (H, "delegate", "T4", ReplyCode.NOT_ALLOWED_NOW, "it is the robot's"),
    (H, "reassign", "T9", ReplyCode.NOT_ALLOWED_NOW, "T9 is not in the robot's schedule"),
    (H, "reassign", "T8", ReplyCode.NOT_ALLOWED_NOW, "it is the human's"),
    (R, "delegate", "T6", ReplyCode.NOT_ALLOWED_NOW, "T6 is not the robot's task in hand"),
    (R, "done", "T6", ReplyCode.NOT_ALLOWED_NOW, "T6 is not the robot's task in hand"),
    # agent not able
    (H, "delegate", "T8", ReplyCode.AGENT_NOT_ABLE, "the robot is not able to do T8"),
    (H, "delegate", "T9", ReplyCode.AGENT_NOT_ABLE, "the robot is not able to do T9"),
    # a message the scheduler does not know
    (H, "swap", "T5", ReplyCode.NOT_ALLOWED_NOW, "unknown message 'swap'"),
]


def test_every_refusal_has_its_code_and_reason(paper_cell):
    ctx = context(paper_cell, "J1")
    ex = _j1_at_30s()
    for source, kind, task, code, words in REFUSALS:
        new, acts = handle(ex, ctx, Message(source, kind, task))
        a = _answer(acts)
        assert (a.code, words in a.reason) == (code, True), (source, kind, task, a.reason)
        assert new == ex, (source, kind, task)  # a refusal changes nothing
        assert not any(isinstance(x, AbortRobot | HomeRobot | Withdraw | Fault) for x in acts)


def test_implicit_messages_with_nothing_in_hand_are_refused(paper_cell):
    """The panel's task 0: DONE/DELEGATE the human's task in hand, REASSIGN the robot's."""
    ctx = context(paper_cell, "J1")
    idle = Execution(schedule=from_lists([["T5"], ["T9"]], [["T6"], ["T1", "T2"]]),
                     finished=frozenset({"T7", "T3", "T8", "T4"}))
    for source, kind, words in [(H, "done", "the human has no task in hand"),
                                (H, "delegate", "the human has no task in hand"),
                                (H, "reassign", "the robot has no task in hand"),
                                (R, "delegate", "the robot has no task in hand")]:
        new, acts = handle(idle, ctx, Message(source, kind, None))
        a = _answer(acts)
        assert a.code is ReplyCode.NOT_ALLOWED_NOW and words in a.reason, (kind, a.reason)
        assert new == idle


def test_every_acceptance_of_section_3_5(paper_cell):
    """The accepted cases side by side, from the same state, with what each must change."""
    ctx = context(paper_cell, "J1")
    ex = _j1_at_30s()
    cases = {
        (H, "done", None): lambda n, a: n.human is None and "T8" in n.finished,
        (H, "delegate", "T5"): lambda n, a: n.schedule.level(R, 0) == ("T6", "T5")
        and n.schedule.level(H, 0) == (),
        (H, "reassign", "T6"): lambda n, a: n.schedule.level(H, 0) == ("T6", "T5")
        and AbortRobot not in map(type, a),
        (H, "reassign", None): lambda n, a: n.robot is None
        and n.schedule.level(H, 0) == ("T4", "T5")
        and [type(x) for x in a][1:] == [AbortRobot, HomeRobot],
        (R, "delegate", None): lambda n, a: n.robot is None
        and n.schedule.level(H, 0) == ("T4", "T5") and HomeRobot("delegate") in a,
        (R, "done", "T4"): lambda n, a: n.robot is None and "T4" in n.finished,
    }
    for (source, kind, task), ok in cases.items():
        new, acts = handle(ex, ctx, Message(source, kind, task))
        assert _answer(acts).accepted, (source, kind, task, _answer(acts).reason)
        assert ok(new, acts), (source, kind, task, new, acts)
