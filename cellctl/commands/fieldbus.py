"""`cellctl sim-robot`, `cellctl sim-bus`, `cellctl sim-panel`: the simulated far world (§6).

Each runs standalone in its own process, so a real `cellctl run` can be tested against them.
Servers bind 127.0.0.1. When a server is listening it prints one JSON line on stdout
(`{"ready": true, "port": …}`), so that a script (or a test) can wait for it and learn the port
when it asked for port 0.
"""

from __future__ import annotations

import asyncio
import json
import signal
import sys
import threading
from typing import TYPE_CHECKING, Any

import click

from cellctl.commands.common import cell_or_exit, fail_input, scenario_or_exit
from cellctl.core.model import Cell
from cellctl.core.scenario import Scenario

if TYPE_CHECKING:
    from sim_bus.motion_sender import WristSender
    from sim_bus.panel_sim import OnWork


def _ready(**info: Any) -> None:
    click.echo(json.dumps({"ready": True, **info}))
    sys.stdout.flush()


# 0 asks the system for any free port (the ready line says which); beyond 65535 is no port.
PORT = click.IntRange(0, 65535)
REMOTE_PORT = click.IntRange(1, 65535)


async def _until_signalled() -> None:
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGTERM, signal.SIGINT):
        loop.add_signal_handler(sig, stop.set)
    await stop.wait()


@click.command("sim-robot")
@click.option("--cell", "cell_path", required=True, type=click.Path(dir_okay=False),
              help="The cell file (robot program numbers, nominal robot times).")
@click.option("--port", type=PORT, default=None,
              help="Modbus TCP port, 0 = any free one [cell robot.modbus_port].")
@click.option("--dashboard-port", type=PORT, default=None,
              help="Dashboard port, 0 = any free one [cell robot.dashboard_port].")
@click.option("--speed", type=click.FloatRange(min=0.001), default=1.0, show_default=True,
              help="Run programs this many times faster than real time.")
@click.option("--scenario", "scenario_path", type=click.Path(dir_okay=False), default=None,
              help="Scenario: robot durations and robot events.")
@click.option("--log", "log_path", type=click.Path(dir_okay=False), default=None,
              help="Append one JSON line per program run.")
@click.option("--program-stopped", is_flag=True,
              help="Start with the robot program stopped (the controller must `play` it).")
@click.option("--local-mode", is_flag=True,
              help="The robot is in Local mode: the Dashboard answers queries but refuses "
                   "every command that acts on the robot, as an e-Series outside Remote Control.")
@click.option("--torn-writes", is_flag=True,
              help="The program sees a multi-register write register by register.")
@click.option("--no-operator-play", "operator_plays", flag_value=False, default=True,
              help="At a stop's `clears` the person at the robot only clears the stop on the "
                   "pendant; power on, brake release and play are left to the controller.")
@click.option("--write-delay-ms", type=click.FloatRange(min=0), default=5.0, show_default=True,
              help="A client's register write reaches the script this much later (cell time).")
@click.option("--reply-delay-ms", type=click.FloatRange(min=0), default=5.0, show_default=True,
              help="Every Dashboard reply comes this much after its command (cell time).")
@click.option("--polyscope", default="5.11.0.108249", show_default=True,
              help="The PolyScope version the Dashboard names (before 5.4: no safetystatus).")
def sim_robot(cell_path: str, port: int | None, dashboard_port: int | None, speed: float,
              scenario_path: str | None, log_path: str | None, program_stopped: bool,
              local_mode: bool, torn_writes: bool, operator_plays: bool,
              write_delay_ms: float, reply_delay_ms: float, polyscope: str) -> None:
    """Simulated UR10e: Modbus TCP server, Dashboard server and the handshake program.

    \b
    A scenario's robot stops (protective_stop, safeguard_stop, emergency_stop) pause or stop
    the program as on a real UR10e; `clears` is the moment the person at the robot clears the
    stop on the pendant (unlocks it, resets the safeguard, releases the e-stop). The program is
    then still PAUSED (STOPPED and powered off after an e-stop) until someone presses play: by
    default that same simulated person powers on, releases the brakes and presses play a
    moment later — on the pendant, so only in --local-mode (Remote Control disables play on
    the pendant); with --no-operator-play it is left to the controller (`[robot] autoplay`,
    `auto_power_on`). Commands are taken on the script's 20 ms poll; a client's write reaches
    the script --write-delay-ms later. Other stops: automatic_mode_safeguard_stop,
    three_position_stop (pause), fault, violation (stop, arm powered off); reduced keeps the
    program running.
    """
    from sim_bus.ur_server import SimRobot

    cell = cell_or_exit(cell_path)
    scenario = scenario_or_exit(scenario_path, cell)
    robot = cell.robot or {}  # its ports are checked (1-65535) with the cell file
    if port is None:
        port = int(robot.get("modbus_port", 502))
    if dashboard_port is None:
        dashboard_port = int(robot.get("dashboard_port", 29999))
    sim = SimRobot(cell, scenario, speed, port=port, dashboard_port=dashboard_port,
                   log_path=log_path, playing=not program_stopped, torn_writes=torn_writes,
                   local_mode=local_mode, operator_plays=operator_plays)
    sim.program.write_delay_s = write_delay_ms / 1000.0
    sim.dashboard.reply_delay_s = reply_delay_ms / 1000.0
    sim.dashboard.polyscope = polyscope

    async def main() -> None:
        await sim.start()
        _ready(port=sim.port, dashboard_port=sim.dashboard.port)
        try:
            await _until_signalled()
        finally:
            await sim.stop()

    try:
        asyncio.run(main())
    except OSError as e:
        fail_input(f"cannot listen: {e}")


@click.command("sim-bus")
@click.option("--port", type=PORT, default=29536, show_default=True,
              help="TCP port of the socketcand-compatible hub (127.0.0.1), 0 = any free one.")
@click.option("--bus-off", "bus_off", type=click.FloatRange(min=0.0, max=3600), default=None,
              metavar="SECONDS",
              help="Do not serve: tell the hub already running on --port to go bus-off for "
                   "SECONDS (every node gets the bus-off error frame; nothing is carried).")
@click.option("--error-passive", is_flag=True,
              help="Do not serve: tell the running hub to send an error-passive error frame.")
def sim_bus(port: int, bus_off: float | None, error_passive: bool) -> None:
    """Simulated CAN bus: a socketcand-compatible hub in raw mode on loopback."""
    from sim_bus.can_hub import CanHub

    if bus_off is not None or error_passive:
        _hub_command(port, f"< busoff {bus_off:g} >" if bus_off is not None
                     else "< errorpassive >")
        return

    async def main() -> None:
        hub = CanHub(port)
        await hub.start()
        _ready(port=hub.port)
        try:
            await _until_signalled()
        finally:
            await hub.stop()

    try:
        asyncio.run(main())
    except OSError as e:
        fail_input(f"cannot listen: {e}")


def _hub_command(port: int, line: str) -> None:
    from sim_bus.can_hub import hub_command

    try:
        reply = hub_command(port, line)
    except OSError as e:
        fail_input(f"no hub on 127.0.0.1:{port}: {e}")
    if "ok" not in reply:
        fail_input(f"the hub refused {line!r}: {reply!r}")
    click.echo(json.dumps({"ok": True, "command": line.strip("<> ")}))


@click.command("sim-panel")
@click.option("--cell", "cell_path", required=True, type=click.Path(dir_okay=False),
              help="The cell file (task numbers, human times, [panel]).")
@click.option("--scenario", "scenario_path", type=click.Path(dir_okay=False), default=None,
              help="Scenario: human durations and human events.")
@click.option("--speed", type=click.FloatRange(min=0.001), default=1.0, show_default=True,
              help="Work this many times faster than real time.")
@click.option("--interface", default=None, help="python-can interface [cell panel.interface].")
@click.option("--channel", default=None, help="CAN channel [cell panel.channel].")
@click.option("--host", default=None, help="socketcand host [cell panel.host].")
@click.option("--port", type=REMOTE_PORT, default=None, help="socketcand port [cell panel.port].")
@click.option("--node", type=click.IntRange(1, 127), default=None,
              help="Panel node id, a CANopen node 1-127 [cell panel.node_id].")
@click.option("--reboot-every", type=click.FloatRange(min=0.05), default=None,
              help="Power-cycle the panel every this many seconds (tests: boot-up again).")
@click.option("--profile", type=click.Choice(["cellctl", "keypad"]), default=None,
              help="The panel: cellctl's (display, replies) or a stock keypad from its EDS "
                   "[cell panel.profile].")
@click.option("--screen", "screen_url", default=None,
              help="Profile keypad: the operator screen's URL the person reads "
                   "(e.g. http://127.0.0.1:8080).")
@click.option("--eds", "eds_path", type=click.Path(dir_okay=False, exists=True), default=None,
              help="Profile keypad: the keypad's EDS [cell panel.eds, else cellctl's keypad].")
def sim_panel(cell_path: str, scenario_path: str | None, speed: float, interface: str | None,
              channel: str | None, host: str | None, port: int | None,
              node: int | None, reboot_every: float | None, profile: str | None,
              screen_url: str | None, eds_path: str | None) -> None:
    """Simulated operator at the push-button panel (or a stock keypad), on a python-can bus."""
    from sim_bus.panel_sim import (
        SimOperator,
        UnknownInterface,
        check_interface,
        open_panel_bus,
        panel_bus_options,
        run_operator,
    )

    cell = cell_or_exit(cell_path)
    scenario = scenario_or_exit(scenario_path, cell)
    opts = panel_bus_options(cell.panel or {}, interface=interface, channel=channel,
                             host=host, port=port)
    try:
        check_interface(opts)  # a bus that can never open is bad input, not a retry
    except UnknownInterface as e:
        fail_input(str(e))
    sender = _wrist_sender(cell, scenario, speed)
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    if (profile or (cell.panel or {}).get("profile", "cellctl")) == "keypad":
        _keypad(cell, opts, scenario, speed, node, screen_url, eds_path, sender, stop)
        return
    op = SimOperator(cell, lambda: open_panel_bus(opts), scenario, speed, node=node,
                     on_work=_wrist_hook(sender), reboot_every_s=reboot_every)
    _ready(interface=opts.get("interface"), channel=opts.get("channel"), node=op.codec.node,
           wrist_stream=cell.monitoring.stream if sender is not None else None)
    try:
        run_operator(op, stop=stop.is_set)
    finally:
        if sender is not None:
            sender.close()


def _keypad(cell: Cell, opts: dict[str, Any], scenario: Scenario, speed: float,
            node: int | None, screen_url: str | None, eds_path: str | None,
            sender: WristSender | None, stop: threading.Event) -> None:
    """The person at a stock keypad, reading the operator screen."""
    from pathlib import Path

    from sim_bus.keypad_node import EDS
    from sim_bus.keypad_sim import KeypadOperator, run_keypad
    from sim_bus.panel_sim import open_panel_bus

    if not screen_url:
        fail_input("--profile keypad needs --screen URL (a keypad has no display: the person "
                   "reads the operator screen)")
    eds = Path(eds_path) if eds_path else None
    if eds is None and (cell.panel or {}).get("eds"):
        eds = Path(str(cell.panel["eds"]))  # type: ignore[index]
        if not eds.is_absolute() and cell.path is not None:
            eds = Path(cell.path).parent / eds
    op = KeypadOperator(cell, lambda: open_panel_bus(opts), str(screen_url), scenario, speed,
                        node=node, eds=eds or EDS, on_work=_wrist_hook(sender))
    _ready(interface=opts.get("interface"), channel=opts.get("channel"), node=op.node_id,
           profile="keypad", wrist_stream=cell.monitoring.stream if sender else None)
    try:
        run_keypad(op, stop=stop.is_set)
    finally:
        if sender is not None:
            sender.close()


def _wrist_sender(cell: Cell, scenario: Scenario, speed: float) -> WristSender | None:
    """The simulated wrist stream (DESIGN §7.4) to the cell's `[monitoring] stream`; none
    when the cell names no stream (the controller then estimates from elapsed time)."""
    if not cell.monitoring.stream:
        return None
    from sim_bus.motion_sender import WristSender

    try:
        return WristSender.for_cell(cell, speed=speed, seed=scenario.seed)
    except ValueError as e:
        fail_input(f"invalid [monitoring] stream: {e}")


def _wrist_hook(sender: WristSender | None) -> OnWork | None:
    """The operator's `on_work(task, start, duration)`: stream one execution of the task."""
    return None if sender is None else sender.on_work


COMMANDS = [sim_robot, sim_bus, sim_panel]
