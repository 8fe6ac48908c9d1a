"""The panel port: the human's presses in (each the core's `Message` from here on) and the
panel's health; the display, the human's task and each press's answer out (DESIGN §8).

The back-end is pluggable (`PanelBackend`): the CAN panel driver over the bus
(`panel_bus.BusPanel`), or, for virtual time, the same driver's logic in-process with the
simulated panel node behind it (`sim.panel.SimPanel`, a `BusPanel` over `LocalPanel`).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass

from cellctl.core.scheduler.execution import Message
from cellctl.runtime.ports.base import Health, Port
from cellctl.runtime.ports.events import PanelHealth
from statecharts.commands import Answered, ShowTask

PanelEvent = Message | PanelHealth


@dataclass(frozen=True)
class PanelDisplay:
    """What the panel shows: the human's task, the level, the cell's state, the job's
    position in the shift, the robot's task and the human's tasks still to start."""

    human_task: str | None
    level: int | None
    state: str  # idle | running | paused | fault | planning | rest
    position: int
    robot_task: str | None
    following: tuple[str, ...] = ()
    journal_fault: bool = False  # the journal cannot be written: fault shown at once


PanelCommand = ShowTask | PanelDisplay | Answered
IO = Callable[[], None]


class PanelBackend(ABC):
    """Where the panel's logic runs: the small face the panel port needs of it."""

    @abstractmethod
    def poll(self, now: float) -> list[PanelEvent]:
        """Presses (as `Message`) and health changes since the last scan, in order."""

    def show_task(self, cmd: ShowTask) -> IO | None:
        """The human's task in hand changed (what the person sees: their next task)."""
        return None

    def show(self, display: PanelDisplay) -> IO | None:
        """The display for this scan (an action for the I/O side, or None: nothing new)."""
        return None

    def answer(self, reply: Answered) -> IO | None:
        """The cell chart's answer to a press (its reply frame), or None."""
        return None

    def health(self) -> Health:
        return Health()

    def next_event(self) -> float | None:
        return None


class PanelPort(Port[PanelEvent, PanelCommand]):
    """The panel as the scan sees it."""

    name = "panel"

    def __init__(self, backend: PanelBackend) -> None:
        self.backend = backend
        self._io: list[IO] = []

    def poll(self, now: float) -> tuple[PanelEvent, ...]:
        return tuple(self.backend.poll(now))

    def apply(self, command: PanelCommand) -> None:
        match command:
            case ShowTask():
                act = self.backend.show_task(command)
            case PanelDisplay():
                act = self.backend.show(command)
            case Answered():
                act = self.backend.answer(command)
        if act is not None:
            self._io.append(act)

    def take_io(self) -> list[IO]:
        io, self._io = self._io, []
        return io

    def health(self) -> Health:
        return self.backend.health()

    def next_event(self) -> float | None:
        return self.backend.next_event()
