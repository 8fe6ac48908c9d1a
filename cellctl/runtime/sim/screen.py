"""The operator screen on the in-process simulated cell (`cellctl sim --screen`): the same
frozen snapshot after each scan, and touches entering as the simulated world's presses do,
with `via = "screen"` (DESIGN §12). `cellctl run` and the bus runner wire the screen in
the controller instead (runtime/service/controller.py, runtime/ports/bus_world.py).
"""

from __future__ import annotations

from typing import Any

from cellctl.core.model import Agent
from cellctl.core.scheduler.execution import Message
from cellctl.runtime.faces.screen import ScreenServer
from cellctl.runtime.faces.screen_state import LastAnswer, screen_state
from cellctl.runtime.ports.screen_press import ScreenPress
from statecharts.commands import Answered


def attach_screen(runner: Any, world: Any, screen: ScreenServer) -> None:
    """Publish after each scan; the screen's presses into the world's next read."""
    pending: list[ScreenPress] = []
    last = [LastAnswer()]
    read = world.read

    def read_with_screen(now: float) -> list[Any]:
        events = list(read(now))
        for p in screen.take_presses():
            pending.append(p)
            events.append(Message(Agent.HUMAN, p.message, p.task, now, via="screen"))
        return events

    def observe(cmd: Any, level: int | None) -> None:
        if not isinstance(cmd, Answered) or cmd.answer.message.source is not Agent.HUMAN:
            return
        a = cmd.answer
        last[0] = LastAnswer(a.message.kind, a.task or a.message.task,
                             "accepted" if a.accepted else "refused", a.reason)
        if a.message.via == "screen":
            p = next((p for p in pending if p.message == a.message.kind), None)
            if p is not None:
                pending.remove(p)
                p.answered("accepted" if a.accepted else "refused", int(a.code), a.reason)

    world.read = read_with_screen
    runner.trail.observers.append(observe)
    runner.before_output.append(
        lambda now: screen.publish(screen_state(runner, None, last[0])))
