"""The panel port's in-process back-end for virtual time: the simulated human presses keys on
sim_bus's simulated panel node, and the real panel driver's logic decodes them.

The node (`sim_bus.panel_node.PanelNode`, a CiA 301 node as strict as a stock panel) and the
driver (`drivers.panel_local.LocalPanel`: button decoding, implicit tasks, duplicates,
replies, NMT, heartbeat supervision) talk over an in-process link on the world's clock; the
bus back-end's own mapping (`ports.panel_bus.BusPanel`) turns the driver's presses into the
core's `Message` and the cell chart's answers into reply frames, which reach the node at
once — so `cellctl sim` runs the same panel code as `cellctl run`, one mapping for both.

Virtual time: a press is handled by the driver at the moment it happens (its `received`
time is the message's time) and waits for the next scan; `next_event` says when, so the
runner still skips the scans in which nothing happens. Between presses neither side is
stepped: both step together at the next call (heartbeats out, in, then the supervision), so
a long jump of the clock is never taken for a lost panel. The panel is powered up and
operational before the shift's first scan (its start-up runs on its own clock, before 0).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from cellctl.core.model import Cell
from cellctl.runtime.ports.base import Health
from cellctl.runtime.ports.panel_bus import BusPanel
from cellctl.runtime.ports.panel_port import IO, PanelDisplay, PanelEvent
from drivers.panel import ButtonPress, driver_options
from drivers.panel import PanelEvent as DriverEvent
from drivers.panel_codec import Button, ButtonCommand, PanelCodec, ReplyResult
from drivers.panel_local import LocalPanel
from sim_bus.panel_node import PanelNode
from statecharts.commands import ShowTask

BOOT_S = 1.0  # the panel is powered up this long before the shift starts
BOOT_STEP_S = 0.1  # its start-up is stepped this often (boot-up, NMT start, heartbeats)
_READY = Health()


class HeldPanel(LocalPanel):
    """`LocalPanel` stepped between scans (at each press): what a step gives waits for the
    scan's poll, as the CAN back-end's queue holds what its thread received."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.held: list[DriverEvent] = []
        self.held_since: float | None = None  # when the first event held was given

    def advance(self, now: float) -> None:
        """Both sides of the link up to `now` (the driver handles what the node sent)."""
        got = super().poll(now)
        if got and self.held_since is None:
            self.held_since = now
        self.held += got

    def answer(self, press: ButtonPress, result: ReplyResult) -> None:
        super().answer(press, result)
        self.advance(self.clock())  # what the step gave waits for the scan, as a press does

    def show(self, *args: Any, **kwargs: Any) -> None:
        super().show(*args, **kwargs)
        self.advance(self.clock())

    def poll(self, now: float | None = None) -> list[DriverEvent]:
        out, self.held, self.held_since = self.held + super().poll(now), [], None
        return out


class SimPanel(BusPanel):
    """The simulated panel node behind the real driver, for the panel port in virtual time.
    `show` is how the simulated human learns the task in hand (what the person is told)."""

    def __init__(self, cell: Cell, clock: Callable[[], float],
                 show: Callable[[ShowTask], None], records: list[dict[str, Any]]) -> None:
        self._world_clock = clock
        self._boot: float | None = -BOOT_S  # the panel's own clock while it starts up
        opts = driver_options(cell)
        opts["keypad"] = None  # the simulated node is the cellctl profile's (DESIGN §7.2)
        codec = PanelCodec(opts["node"], opts["controller"])
        driver = HeldPanel.from_cell(cell, lambda send: PanelNode(codec, send),
                                     clock=self._clock, **opts)
        super().__init__(cell, driver, records, stamp_received=True)
        self.held: HeldPanel = driver
        self.node: PanelNode = driver.peer
        self._seen = show
        self._display: PanelDisplay | None = None
        self._power_up()

    def _clock(self) -> float:
        return self._boot if self._boot is not None else self._world_clock()

    def _power_up(self) -> None:
        """Boot-up, NMT start, the SDO set-up and the first heartbeats, before the shift: the
        panel is online and operational at the first scan (its records carry their t < 0)."""
        while self._boot is not None and self._boot < -1e-9:
            self.held.advance(self._boot)
            self._boot += BOOT_STEP_S
        self.poll(self._clock())  # online: the chart starts with a panel it can hear
        self._boot = None
        if not (self.driver.online and self.node.operational):
            raise RuntimeError("the simulated panel did not start: "
                               f"{self.driver.status.reason or 'not operational'}")

    def press(self, message: str, task: str | None) -> Button:
        """The simulated human presses a key now: the button frame (task 0 when the press
        names no task: the driver takes the current one) through the driver's logic."""
        number = self.cell.tasks[task].number if task is not None else 0
        b = self.node.press(ButtonCommand[message.upper()], number)
        self.held.advance(self._clock())
        return b

    def poll(self, now: float) -> list[PanelEvent]:
        """Nothing given since the last scan: nothing to read (the study runs thousands of
        shifts through here; the driver is stepped at presses, answers and display changes)."""
        return super().poll(now) if self.held.held else []

    def health(self) -> Health:
        return _READY if self.driver.online else super().health()

    def show(self, display: PanelDisplay) -> IO | None:
        """Only a change is mapped (the display is given every scan)."""
        if display == self._display and not display.journal_fault:
            return None
        self._display = display
        return super().show(display)

    def show_task(self, cmd: ShowTask) -> IO | None:
        super().show_task(cmd)
        return lambda: self._seen(cmd)

    def next_event(self) -> float | None:
        return self.held.held_since
