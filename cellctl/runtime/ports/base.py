"""The port face: what the scan sees of one device (DESIGN §8).

One port per device — robot, panel, wrist, planner, plant — each with a small abstract face
generic over its event and command types: `poll(now)` gives the events since the last scan
(frozen values, one type per crossing: `ports.events`), `apply(command)` hands it one of the
output image's commands, `health()` says whether it is ready and why not, and `next_event()`
tells a virtual clock when the port can next have something to say. Back-ends (over the
buses, or in-process for virtual time) fill in the face; the scan cannot tell them apart.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Generic, TypeVar

E = TypeVar("E")
C = TypeVar("C")


@dataclass(frozen=True)
class Health:
    """A peer's readiness; `reason` says why when it is not ready."""

    ready: bool = True
    reason: str | None = None


class Port(ABC, Generic[E, C]):
    """One device as the scan sees it: typed events in, typed commands out."""

    name: str = "port"

    @abstractmethod
    def poll(self, now: float) -> tuple[E, ...]:
        """The events since the last scan, in order (memory only: never waits on a wire)."""

    @abstractmethod
    def apply(self, command: C) -> None:
        """One command of the scan's output image (memory only: the I/O side writes it)."""

    def health(self) -> Health:
        """Ready, or not ready and why (the input image carries it)."""
        return Health()

    def next_event(self) -> float | None:
        """Virtual time: when this port can next produce an event (None: not by itself)."""
        return None
