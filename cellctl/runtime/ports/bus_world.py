"""The scan's world over the real buses: the cell's ports with their bus back-ends.

The same `CellPorts` as the in-process simulated cell, but every input comes off a wire
through an I/O thread: robot state and events from the robot poller (the driver on its own
thread: ports/robot_poller.py, ports/robot_backends.BusRobot), button presses and the panel's
health from the panel driver (its own I/O thread: ports/panel_bus.BusPanel), wrist frames
from the wrist stream (its own receiver thread: ports/wrist_port.py). Nothing here touches a
socket or waits, so a dead peer shows up as "not ready, because …", never as a stalled scan.

Event times are the cell clock's `now` of the scan that read them. Whatever is at the far end —
the simulators of sim_bus or the real cell — this module cannot tell.
"""

from __future__ import annotations

from typing import Any

from cellctl.core.model import Cell
from cellctl.runtime.ports.cell_ports import CellPorts
from cellctl.runtime.ports.panel_bus import BusPanel
from cellctl.runtime.ports.panel_port import PanelPort
from cellctl.runtime.ports.robot_backends import BusRobot
from cellctl.runtime.ports.robot_poller import RobotPoller
from cellctl.runtime.ports.robot_port import RobotPort
from cellctl.runtime.ports.wrist_port import WristPort
from drivers.panel import PanelDriver
from drivers.wrist_stream import WristStream


class BusWorld(CellPorts):
    """The controller's side of the wires for one shift."""

    def __init__(self, cell: Cell, robot: RobotPoller, panel: PanelDriver,
                 wrists: WristStream | None = None, monitor: Any = None) -> None:
        records: list[dict[str, Any]] = []  # for the journal: what the wires said
        self.poller = robot
        self.panel_driver = panel
        self.bus_panel = BusPanel(cell, panel, records)
        super().__init__(cell, RobotPort(cell, BusRobot(robot), records),
                         PanelPort(self.bus_panel),
                         WristPort(wrists, monitor, records) if wrists is not None else None,
                         records)
        self.started = False

    def start(self) -> None:
        """Start the I/O threads (the robot poller's start-up checks run there)."""
        self.started = True
        self.poller.start()
        self.panel_driver.start()

    def close(self) -> None:
        if self.wrist is not None:
            self.wrist.close()
        self.panel_driver.close()
        self.poller.stop()

    def io_stalled(self, limit_s: float) -> str | None:
        """An I/O thread dead (or silent) for longer than `limit_s`, or None: the service's
        watchdog pings stop on it, so systemd restarts the service (DESIGN §8)."""
        if self.poller.started.is_set() and self.poller.age > limit_s:
            return f"robot I/O silent for {self.poller.age:.1f} s"
        if self.wrist is not None and not self.wrist.health().ready:
            return "wrist receiver dead"
        return None

    @property
    def screen(self) -> Any:
        """The operator screen (runtime/faces/screen.py): its touches enter as presses."""
        return self.bus_panel.screen

    @screen.setter
    def screen(self, value: Any) -> None:
        self.bus_panel.screen = value

    @property
    def panel_online(self) -> bool:
        return self.bus_panel.online
