"""A shift over real loopback sockets: the simulators as processes, the controller on the buses.

`cellctl sim-bus`, `cellctl sim-robot` and `cellctl sim-panel` are started as processes of
their own on 127.0.0.1 (any free ports, read from their ready lines); the controller's charts
run on the scan runner against a BusWorld (the UR driver over Modbus TCP and the Dashboard,
the panel driver over python-can's socketcand client), on a clock accelerated `speed` times,
as are the simulators. When the cell asks for OE-DTW on a wrist stream, the controller
listens on it and the simulated operator streams its wrists there. The scan period is
stretched by the same factor, so a scan still has 10 ms of wall time for its socket round
trips. Every process is stopped on the way out.
"""

from __future__ import annotations

import dataclasses
import json
import os
import selectors
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from cellctl.core.model import Cell
from cellctl.core.scenario import NOMINAL, Scenario
from cellctl.runtime.service.controller import Controller, StartupError
from cellctl.runtime.sim.simulate import pinned_plans

READY_TIMEOUT_S = 20.0
ONLINE_TIMEOUT_S = 15.0


class BusCellError(RuntimeError):
    """A simulator did not start, or the controller could not reach it."""


class SimProcess:
    """A `cellctl` simulator process that has printed its ready line."""

    def __init__(self, args: list[str], log_dir: Path) -> None:
        self.args = args
        self.log_path = log_dir / f"{args[0]}.log"
        self._log = self.log_path.open("wb")
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        self.p = subprocess.Popen([sys.executable, "-m", "cellctl", *args],
                                  stdout=subprocess.PIPE, stderr=self._log, env=env)
        self.info = self._ready()

    def _ready(self) -> dict[str, Any]:
        assert self.p.stdout is not None
        sel = selectors.DefaultSelector()
        sel.register(self.p.stdout, selectors.EVENT_READ)
        deadline = time.monotonic() + READY_TIMEOUT_S
        while time.monotonic() < deadline and self.p.poll() is None:
            if sel.select(timeout=0.1):
                line = self.p.stdout.readline()
                try:
                    info = json.loads(line)
                except ValueError:
                    continue
                if isinstance(info, dict) and info.get("ready"):
                    return info
        self.stop()
        raise BusCellError(f"cellctl {' '.join(self.args)} did not start; see {self.log_path}")

    def stop(self) -> None:
        if self.p.poll() is None:
            self.p.send_signal(signal.SIGTERM)
            try:
                self.p.wait(5)
            except subprocess.TimeoutExpired:
                self.p.kill()
                self.p.wait(5)
        if self.p.stdout is not None:
            self.p.stdout.close()
        self._log.close()


@contextmanager
def simulators(cell_path: Path, scenario_path: Path | None, speed: float,
               log_dir: Path, robot_args: tuple[str, ...] = (),
               panel_args: tuple[str, ...] = (),
               local_mode: bool = True) -> Iterator[dict[str, Any]]:
    """sim-bus, sim-robot and sim-panel on free loopback ports; their ports while they run
    (and the processes, under "procs", for tests that kill or restart one). The robot is in
    Local mode unless told otherwise: with `autoplay = false` (the default) the person at the
    robot plays the program on the pendant after a stop, which only Local mode allows."""
    if local_mode:
        robot_args = ("--local-mode", *robot_args)
    procs: list[SimProcess] = []
    scen = ["--scenario", str(scenario_path)] if scenario_path else []
    try:
        hub = SimProcess(["sim-bus", "--port", "0"], log_dir)
        procs.append(hub)
        robot = SimProcess(["sim-robot", "--cell", str(cell_path), "--port", "0",
                       "--dashboard-port", "0", "--speed", f"{speed:g}", *scen,
                       *robot_args], log_dir)
        procs.append(robot)
        panel = SimProcess(["sim-panel", "--cell", str(cell_path), "--speed", f"{speed:g}",
                       "--interface", "socketcand", "--host", "127.0.0.1",
                       "--port", str(hub.info["port"]), "--channel", "can0", *scen,
                       *panel_args], log_dir)
        procs.append(panel)
        yield {"hub": hub.info["port"], "modbus": robot.info["port"],
               "dashboard": robot.info["dashboard_port"], "node": panel.info.get("node", 0x15),
               "procs": {"hub": hub, "robot": robot, "panel": panel}}
    finally:
        for p in reversed(procs):
            p.stop()


def wired_cell(cell: Cell, ports: dict[str, Any]) -> Cell:
    """The cell as the controller sees it on these simulators: their ports."""
    robot = dict(cell.robot or {}, host="127.0.0.1", modbus_port=ports["modbus"],
                 dashboard_port=ports["dashboard"])
    panel = {k: v for k, v in (cell.panel or {}).items()
             if k in ("node_id", "controller_node", "heartbeat_timeout_ms")}
    panel.update(interface="socketcand", host="127.0.0.1", port=ports["hub"], channel="can0",
                 node_id=ports["node"])
    return dataclasses.replace(cell, robot=robot, panel=panel)


def run_shift(cell: Cell, cell_path: Path, scenario: Scenario = NOMINAL,
              scenario_path: Path | None = None, *, speed: float = 10.0,
              reschedule: bool = True, log_dir: Path | None = None,
              observer: Callable[[Controller, float], None] | None = None,
              screen_port: int | None = None, board: Any = None) -> dict[str, Any]:
    """The shift of `cell` over the simulated buses; DESIGN §6's `sim --json` shape. The
    controller is `cellctl run`'s (runtime/service/controller.py), without a journal. `observer` is
    called on the scan thread after each scan's records (the demo's live view): keep it short.
    `board`: the snapshots go there (the demo's OPC UA server serves it)."""
    tmp = None
    if log_dir is None:
        tmp = tempfile.TemporaryDirectory(prefix="cellctl-bus-")
        log_dir = Path(tmp.name)
    log_dir.mkdir(parents=True, exist_ok=True)
    try:
        with simulators(cell_path, scenario_path, speed, log_dir) as ports:
            from cellctl.runtime.faces.screen import ScreenServer

            screen = None if screen_port is None else ScreenServer("127.0.0.1", screen_port)
            ctl = Controller(wired_cell(cell, ports), speed=speed, reschedule=reschedule,
                             first_plan=pinned_plans(scenario), screen=screen,
                             board=board)
            if observer is not None:
                ctl.on_scan.append(lambda now: observer(ctl, now))
            try:
                ctl.start(ONLINE_TIMEOUT_S, lambda *_: None)
                result = ctl.run()
                result["bus"] = {"scans": ctl.runner.stats.scans,
                                 "overruns": ctl.runner.stats.overruns, "speed": speed,
                                 "panel": dict(ctl.panel.counters),
                                 "robot_writes": ctl.driver.counters.get("writes", 0),
                                 "plans_solved": ctl.planning.solves}
                return result
            except StartupError as e:
                raise BusCellError(f"simulators not reachable: {e}") from e
            finally:
                ctl.close()
    finally:
        if tmp is not None:
            tmp.cleanup()
