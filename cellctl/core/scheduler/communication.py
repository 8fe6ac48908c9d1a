"""Communication (paper Alg. 3, DESIGN §3.5): the agents' messages, answered one by one.

What already happened (a task done, a task cut by a stop) is taken first; then the human's
requests (the operator's decisions have priority), then the robot's. Every message gets an
Answer: accepted, or refused with the panel's reply code and a reason a person can read. A
swap may push a job-quality metric over its bound — that is allowed at run time; the next
job's plan reads the real values.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import replace

from cellctl.core.levels import level_number
from cellctl.core.model import Agent
from cellctl.core.scheduler.execution import (
    AbortRobot,
    Action,
    Answer,
    Context,
    Execution,
    Fault,
    HomeRobot,
    Message,
    ReplyCode,
    Withdraw,
)
from cellctl.core.scheduler.schedule import (
    Schedule,
    blocked_task,
    join_level,
    push_front,
    remove,
)

FACTS = ("done", "interrupted")  # what already happened: monitorR and the human's done


def _order(m: Message) -> int:
    if m.kind in FACTS:
        return 0
    return 1 if m.source is Agent.HUMAN else 2


def communicate(ex: Execution, ctx: Context, messages: Iterable[Message]
                ) -> tuple[Execution, list[Action]]:
    """Handle this scan's messages: facts first, then human requests, then the robot's.

    Alg. 1 checks monitorR and the human's done before Communication, so a task that ended in
    this scan is finished before a reassign or delegate of it is judged (it is refused as
    finished, not done twice). Stable within each group.
    """
    ordered = sorted(messages, key=_order)
    actions: list[Action] = []
    for m in ordered:
        ex, acts = handle(ex, ctx, m)
        actions.extend(acts)
    return ex, actions


def handle(ex: Execution, ctx: Context, m: Message) -> tuple[Execution, list[Action]]:
    """One message: the new execution state and the actions it asks for (an Answer first)."""
    handler = _HANDLERS.get((m.source, m.kind))
    if handler is not None:
        return handler(ex, ctx, m)
    return ex, [_refuse(m, ReplyCode.NOT_ALLOWED_NOW, f"unknown message {m.kind!r}", m.task)]


def _refuse(m: Message, code: ReplyCode, reason: str, task: str | None) -> Answer:
    return Answer(message=m, code=code, reason=reason, task=task)


def _accept(m: Message, reason: str, task: str) -> Answer:
    return Answer(message=m, code=ReplyCode.ACCEPTED, reason=reason, task=task)


def _check_task(ex: Execution, ctx: Context, m: Message, task: str | None,
                implicit: str) -> Answer | None:
    """The refusals common to every message about a task: none, unknown, finished."""
    if task is None:
        return _refuse(m, ReplyCode.NOT_ALLOWED_NOW, f"no task given and {implicit}", None)
    if task not in ctx.tasks:
        where = "is not a task of job " + ctx.job if task in ctx.known else "is not a task"
        return _refuse(m, ReplyCode.UNKNOWN_TASK, f"{task} {where}", task)
    if task in ex.finished:
        return _refuse(m, ReplyCode.NOT_ALLOWED_NOW, f"{task} is already finished", task)
    return None


def _done(ex: Execution, ctx: Context, m: Message, agent: Agent) -> tuple[Execution, list[Action]]:
    task = m.task if m.task is not None else ex.in_hand(agent)
    bad = _check_task(ex, ctx, m, task, f"the {agent} has no task in hand")
    if bad is not None:
        return ex, [bad]
    assert task is not None
    if ex.in_hand(agent) != task:
        return ex, [_refuse(m, ReplyCode.NOT_ALLOWED_NOW,
                            f"{task} is not the {agent}'s task in hand "
                            f"({ex.in_hand(agent) or 'none'})", task)]
    return ex.finish(agent, task), [_accept(m, f"{task} done by the {agent}", task)]


def _would_block(ex: Execution, ctx: Context, new: Execution, task: str) -> str | None:
    in_hand = [t for t in (new.human, new.robot) if t is not None]
    stuck = blocked_task(new.schedule, new.level, ctx.preds, new.finished, in_hand)
    if stuck is None:
        return None
    missing = sorted(ctx.preds.get(stuck, frozenset()) - new.finished - set(in_hand))
    return (f"moving {task} would leave {stuck} waiting for "
            f"{', '.join(missing) or 'a task behind the level barrier'}")


def _moved(ex: Execution, schedule: Schedule, task: str) -> Execution:
    """`ex` with a message's new schedule. Reschedule's moves not started stay undoable
    (pulled.py), but `task`, which the message has placed, is no longer one of them."""
    return replace(ex, schedule=schedule, pulled=tuple([t for t in ex.pulled if t != task]))


def _human_delegate(ex: Execution, ctx: Context, m: Message) -> tuple[Execution, list[Action]]:
    """Delegate: a task of the human's joins the robot's level (at its end, or before a
    task there that needs it)."""
    new, acts, in_hand = _hand_over(
        ex, ctx, m, Agent.HUMAN, "delegated",
        lambda s, task: join_level(s, Agent.ROBOT, ex.level, task, ctx.preds))
    if in_hand is not None:
        acts.append(Withdraw(in_hand))
    return new, acts


def _reassign(ex: Execution, ctx: Context, m: Message) -> tuple[Execution, list[Action]]:
    """Reassign: a task of the robot's becomes the human's next one (aborted if running)."""
    new, acts, running = _hand_over(
        ex, ctx, m, Agent.ROBOT, "reassigned",
        lambda s, task: push_front(s, Agent.HUMAN, ex.level, task))
    if running is not None:
        acts += [AbortRobot(running, "reassign"), HomeRobot("reassign")]
    return new, acts


def _hand_over(ex: Execution, ctx: Context, m: Message, source: Agent, verb: str,
               place: Callable[[Schedule, str], Schedule]
               ) -> tuple[Execution, list[Action], str | None]:
    """Move a task of `source`'s (in hand or waiting) to the other agent: delegate and
    reassign differ only in where the task lands and what stops the one in hand. The new
    execution, the actions (a refusal leaves `ex`) and the task if it was in hand."""
    target = source.other
    task = m.task if m.task is not None else ex.in_hand(source)
    bad = _check_task(ex, ctx, m, task, f"the {source} has no task in hand")
    if bad is not None:
        return ex, [bad], None
    assert task is not None
    where = ex.schedule.find(task)
    in_hand = ex.in_hand(source) == task
    if not in_hand and (where is None or where[0] is not source):
        owner = f"the {target}'s" if ex.in_hand(target) == task or (
            where and where[0] is target) else "no one's"
        return ex, [_refuse(m, ReplyCode.NOT_ALLOWED_NOW,
                            f"{task} is not in the {source}'s schedule (it is {owner})",
                            task)], None
    if not ctx.able(target, task):
        return ex, [_refuse(m, ReplyCode.AGENT_NOT_ABLE, f"the {target} is not able to do {task}",
                            task)], None
    new = ex.holding(source, None) if in_hand else ex
    new = _moved(new, place(remove(new.schedule, task), task), task)
    why = _would_block(ex, ctx, new, task)
    if why is not None:
        return ex, [_refuse(m, ReplyCode.NOT_ALLOWED_NOW, why, task)], None
    accept = _accept(m, f"{task} {verb} to the {target} (level {level_number(ex.level)})", task)
    return new, [accept], task if in_hand else None


def _robot_delegate(ex: Execution, ctx: Context, m: Message) -> tuple[Execution, list[Action]]:
    """The robot failed T_R (or ran past its timeout and was aborted): hand it to the human."""
    task = m.task if m.task is not None else ex.robot
    bad = _check_task(ex, ctx, m, task, "the robot has no task in hand")
    if bad is not None:
        return ex, [bad]
    assert task is not None
    if ex.robot != task:
        return ex, [_refuse(m, ReplyCode.NOT_ALLOWED_NOW,
                            f"{task} is not the robot's task in hand", task)]
    why = f" ({m.why})" if m.why else ""
    if not ctx.able(Agent.HUMAN, task):
        reason = f"the robot could not do {task}{why} and the human is not able to do it"
        return ex.holding(Agent.ROBOT, None), [
            _refuse(m, ReplyCode.AGENT_NOT_ABLE, reason, task), Fault(reason, task)]
    new = ex.holding(Agent.ROBOT, None)
    new = _moved(new, push_front(new.schedule, Agent.HUMAN, ex.level, task), task)
    return new, [_accept(m, f"the robot could not do {task}{why}: the human takes it", task),
                 HomeRobot("delegate")]


def _robot_interrupted(ex: Execution, ctx: Context, m: Message
                       ) -> tuple[Execution, list[Action]]:
    """An emergency stop cut T_R short: it goes back to the front of the robot's level."""
    task = m.task if m.task is not None else ex.robot
    if task is None or ex.robot != task:
        return ex, [_refuse(m, ReplyCode.NOT_ALLOWED_NOW, "the robot has no such task in hand",
                            task)]
    new = ex.holding(Agent.ROBOT, None)
    new = _moved(new, push_front(new.schedule, Agent.ROBOT, ex.level, task), task)
    return new, [_accept(m, f"{task} interrupted ({m.why}): the robot redoes it", task)]


Handler = Callable[[Execution, Context, Message], tuple[Execution, list[Action]]]
_HANDLERS: dict[tuple[Agent, str], Handler] = {
    (Agent.HUMAN, "done"): lambda ex, ctx, m: _done(ex, ctx, m, Agent.HUMAN),
    (Agent.HUMAN, "delegate"): _human_delegate,
    (Agent.HUMAN, "reassign"): _reassign,
    (Agent.ROBOT, "done"): lambda ex, ctx, m: _done(ex, ctx, m, Agent.ROBOT),
    (Agent.ROBOT, "delegate"): _robot_delegate,
    (Agent.ROBOT, "interrupted"): _robot_interrupted,
}
