"""The wrist port: the skeleton stream's frames to the human monitor (OE-DTW), and the
human's task in hand from the scan, so the monitor knows which template a frame follows.

Its frames do not enter the input image: the monitor takes them as they come and the scan
asks it for the human's remaining time. A malformed datagram is a counted, logged, journaled
fault of that peer (DESIGN §8), never an exception in the scan.
"""

from __future__ import annotations

from typing import Any, Never

from cellctl.runtime.ports.base import Health, Port
from drivers.wrist_stream import WristStream
from statecharts.commands import ShowTask


class WristPort(Port[Never, ShowTask]):
    """The wrist stream (its own receiver thread) feeding the monitor."""

    name = "wrist"

    def __init__(self, stream: WristStream, monitor: Any,
                 records: list[dict[str, Any]]) -> None:
        self.stream = stream
        self.monitor = monitor if hasattr(monitor, "feed") else None
        self.records = records
        self._task: str | None = None
        self._bad = 0

    def poll(self, now: float) -> tuple[Never, ...]:
        bad = self.stream.counters.malformed
        if bad != self._bad:  # a counted, logged, journaled fault of that peer
            self._bad = bad
            self.records.append({"kind": "peer_fault", "t": now, "peer": "wrist",
                                 "count": bad, "reason": self.stream.last_malformed})
        for f in self.stream.poll():
            if self.monitor is not None:
                self.monitor.feed(f.values, f.t)
        return ()

    def apply(self, command: ShowTask) -> None:
        if self.monitor is not None and command.task != self._task:
            if command.task:
                self.monitor.start(command.task)  # its start on the stream: the 1st frame
            else:
                self.monitor.stop()
        self._task = command.task

    def health(self) -> Health:
        alive = self.stream.alive
        return Health(alive, None if alive else "wrist receiver dead")

    def close(self) -> None:
        self.stream.close()
