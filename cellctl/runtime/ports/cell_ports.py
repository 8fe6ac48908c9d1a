"""The one world the scan talks to: the cell's ports (robot, panel, wrist), whatever their
back-ends (DESIGN §8).

`read` polls each port in a fixed order (robot, panel, wrist) into the input image's events;
`prepare` hands each port its share of the output image and collects what the I/O side is to
do, in order (robot operations, the display, each press's reply frame); `release` runs it
(the journal's writer calls it once the scan's records are committed); `write` does both at
once. The bus world (`bus_world.BusWorld`) and the in-process simulated cell
(`sim.world.SimWorld`) are this class with other back-ends, not two worlds.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from cellctl.core.model import Cell
from cellctl.runtime.ports.base import Health
from cellctl.runtime.ports.events import PanelHealth, RobotStatus
from cellctl.runtime.ports.panel_port import PanelDisplay, PanelEvent, PanelPort
from cellctl.runtime.ports.robot_port import RobotPort
from cellctl.runtime.ports.wrist_port import WristPort
from cellctl.runtime.scan.image import OutputImage
from statecharts.commands import RobotCommand, ShowTask

IO = Callable[[], None]


class CellPorts:
    """The robot, panel and wrist ports of one shift."""

    def __init__(self, cell: Cell, robot: RobotPort, panel: PanelPort,
                 wrist: WristPort | None = None,
                 records: list[dict[str, Any]] | None = None) -> None:
        self.cell = cell
        self.robot = robot
        self.panel = panel
        self.wrist = wrist
        self.records: list[dict[str, Any]] = robot.records if records is None else records
        self.level: int | None = None
        self.journal_reason: str | None = None  # the journal cannot be written: why
        self.human_next: tuple[str, ...] = ()  # the human's tasks still to start (a keypad)
        self._human_task: str | None = None

    # the scan's face --------------------------------------------------------------------
    def read(self, now: float) -> list[RobotStatus | PanelEvent]:
        """The ports' events since the last scan (robot, then panel), in order."""
        self._advance(now)
        events: list[RobotStatus | PanelEvent] = list(self.robot.poll(now))
        events += self.panel.poll(now)
        if self.wrist is not None:
            self.wrist.poll(now)
        return events

    def health(self) -> tuple[Health, Health]:
        """The robot's and the panel's readiness for the input image."""
        return self.robot.health(), self.panel.health()

    def next_event(self) -> float | None:
        times = [t for t in (self.robot.next_event(), self.panel.next_event(),
                             self._next_own()) if t is not None]
        return min(times) if times else None

    def start_job(self, job: str, t0: float) -> None:
        self.robot.position += 1

    def withdraw(self, reason: str) -> None:
        """The cell faulted: a command not yet taken must never start (DESIGN §7.1)."""
        self.robot.withdraw(reason)

    def write(self, image: OutputImage) -> None:
        """The scan's output image to the I/O side at once (no journal in between)."""
        self.release(self.prepare(image))

    def release(self, actions: list[IO]) -> None:
        """Hand a prepared output image to the I/O side (thread-safe for the bus: the
        journal's writer calls it once the scan's records are committed)."""
        for act in actions:
            act()
        self._settled()

    def prepare(self, image: OutputImage) -> list[IO]:
        """The scan's output image as the ports' operations, not yet handed over: robot
        operations (each with the CMD_SEQ chosen and journaled with it), the display (a
        robot that cannot work shows as fault while the job runs) and each press's reply."""
        self._set_time(image.time)
        for c in image.commands:
            if isinstance(c, ShowTask):
                if self.wrist is not None:
                    self.wrist.apply(c)
                self.panel.apply(c)
                self._human_task, self.level = c.task, c.level
                self.robot.level = c.level
            elif isinstance(c, RobotCommand):
                self.robot.apply(c)
        state = image.display
        if self.journal_reason or (state == "running" and self.robot.reason):
            state = "fault"
        self.panel.apply(PanelDisplay(self._human_task, self.level, state,
                                      self.robot.position, self.robot.track.task,
                                      self.human_next, bool(self.journal_reason)))
        for r in image.replies:
            self.panel.apply(r)
        return self.robot.take_io() + self.panel.take_io()

    # back-end hooks ---------------------------------------------------------------------
    def _advance(self, now: float) -> None:
        """The world's own time moves to `now` (the simulated cell: its events up to now)."""

    def _set_time(self, now: float) -> None:
        """The world's clock reads `now` (the output image's time); nothing happens yet."""

    def _next_own(self) -> float | None:
        """When the world's own next event is due (the simulated human's), or None."""
        return None

    def _settled(self) -> None:
        """After the operations were handed over (in-process: the robot answers at once)."""
        self.robot.settle()

    # what the controller reads ----------------------------------------------------------
    @property
    def robot_reason(self) -> str | None:
        return self.robot.reason

    @property
    def position(self) -> int:
        return self.robot.position

    @position.setter
    def position(self, value: int) -> None:
        self.robot.position = value

    @property
    def last_seq(self) -> int | None:
        return self.robot.last_seq

    @last_seq.setter
    def last_seq(self, value: int | None) -> None:
        self.robot.last_seq = value

    def adopt(self, task: str) -> None:
        self.robot.adopt(task)


__all__ = ["CellPorts", "PanelHealth"]
