"""The simulated operator's wrist stream: executions sent as UDP datagrams in (scaled) real time.

The simulated panel operator calls `on_work(task, start, duration)` when it begins a task, with
`start` and `duration` on its own clock (wall seconds: at `--speed X` a task of D cell seconds
is worked for D / X wall seconds). The sender then streams one perturbed execution of the
task's template lasting `duration * speed` cell seconds, frame by frame at the template's rate
in cell time (so X times faster on the wall clock), as the JSON datagrams of DESIGN §7.4. The
timestamps run on a clock X times faster than the caller's, `t = (start + wall time into the
task) * speed`: frame spacing is 1/30 s of cell time whatever the speed, and t never goes back
from one task to the next. Dropped frames are simply not sent. A new `on_work` (or `stop`)
ends the execution in progress, as when the operator presses DONE early or is moved to another
task.

The datagram is encoded here with `json` directly, not with the driver's code, so the simulator
and the controller cannot agree on a wrong format by sharing it.
"""

from __future__ import annotations

import json
import socket
import threading
import time
from collections.abc import Callable, Mapping
from urllib.parse import urlparse

import numpy as np

from cellctl.core.model import Cell
from cellctl.logs import get_logger
from sim_bus.human_motion import (
    MotionTrace,
    Perturbation,
    Template,
    cell_templates,
    execute,
    make_template,
)

log = get_logger("cellctl.sim_bus.human", agent="human")


def encode(t: float, frame: np.ndarray) -> bytes:
    """One wrist datagram: t in seconds, positions in metres (0.1 mm resolution)."""
    v = [round(float(x), 4) for x in frame]
    return json.dumps({"t": round(float(t), 4), "left": v[0:3], "right": v[3:6]},
                      separators=(",", ":")).encode()


class WristSender:
    """Streams executions of task templates to a wrist-stream receiver over UDP."""

    def __init__(self, templates: Mapping[str, Template], *, host: str = "127.0.0.1",
                 port: int = 5600, speed: float = 1.0, seed: int = 0,
                 perturbation: Perturbation | None = None,
                 clock: Callable[[], float] = time.monotonic) -> None:
        if not speed > 0:
            raise ValueError(f"speed must be > 0, got {speed}")
        self.templates = dict(templates)
        self.address = (host, port)
        self.speed = speed
        self.seed = seed
        self.perturbation = perturbation
        self.clock = clock
        self.sent = 0
        self.executions = 0
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()

    @classmethod
    def for_cell(cls, cell: Cell, url: str | None = None, *, speed: float = 1.0,
                 seed: int = 0, perturbation: Perturbation | None = None) -> WristSender:
        """A sender for the cell's human tasks, to `url` (default: the cell's stream)."""
        url = url or cell.monitoring.stream or "udp://127.0.0.1:5600"
        u = urlparse(url)
        if u.scheme != "udp" or not u.hostname:
            raise ValueError(f"wrist stream must be udp://HOST:PORT, got {url!r}")
        return cls(cell_templates(cell, seed), host=u.hostname, port=u.port or 5600,
                   speed=speed, seed=seed, perturbation=perturbation)

    def execution(self, task: str, duration: float) -> MotionTrace:
        """The next execution of `task` lasting `duration` cell seconds (a new one each call)."""
        tpl = self.templates.get(task)
        if tpl is None:  # a task with no template: the controller will fall back to elapsed
            tpl = make_template(task, duration, self.seed)
            self.templates[task] = tpl
        self.executions += 1
        return execute(tpl, duration, seed=self.seed * 100_003 + self.executions,
                       perturbation=self.perturbation)

    def on_work(self, task: str, start: float, duration: float) -> MotionTrace:
        """The operator begins `task` at `start` for `duration` (caller's clock): stream it."""
        self.stop()
        ex = self.execution(task, duration * self.speed)
        with self._lock:
            self._stop = threading.Event()
            self._thread = threading.Thread(target=self._stream, args=(ex, start, self._stop),
                                            name=f"wrist-{task}", daemon=True)
            self._thread.start()
        log.info("streaming wrist frames", task=task, duration=duration, frames=len(ex.times))
        return ex

    def _stream(self, ex: MotionTrace, start: float, stop: threading.Event) -> None:
        wall0 = self.clock()
        for t, frame in zip(ex.times, ex.frames, strict=True):
            delay = wall0 + t / self.speed - self.clock()
            if delay > 0 and stop.wait(delay):
                return
            if stop.is_set():
                return
            try:
                self._sock.sendto(encode(start * self.speed + t, frame), self.address)
                self.sent += 1
            except OSError as e:  # nobody listening is fine for UDP; log anything else once
                log.debug("wrist datagram not sent", task=ex.task, error=str(e))

    def busy(self) -> bool:
        th = self._thread
        return th is not None and th.is_alive()

    def wait(self, timeout: float | None = None) -> bool:
        """Wait for the execution in progress to be sent; True if it has been."""
        th = self._thread
        if th is not None:
            th.join(timeout)
        return not self.busy()

    def stop(self) -> None:
        """End the execution in progress (DONE pressed, or another task begun)."""
        with self._lock:
            self._stop.set()
            th = self._thread
        if th is not None and th is not threading.current_thread():
            th.join(timeout=1.0)

    def close(self) -> None:
        self.stop()
        self._sock.close()

    def __enter__(self) -> WristSender:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
