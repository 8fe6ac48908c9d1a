"""`cellctl sim CELL`: run the shift on the in-process simulated cell and report it.

Virtual time by default (a discrete-event clock: the paper's shift runs in well under a second);
`--speed X` runs the same charts on an accelerated real clock. The JSON is DESIGN §6's. Exit 0
when the shift completes, 1 when it ends in fault or on a job with no plan (the JSON is still
printed), 2 on an invalid cell file or scenario.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import click

from cellctl.commands.common import (
    cell_or_exit,
    fail_input,
    json_errors,
    print_json,
    scenario_or_exit,
)
from cellctl.core.model import Cell
from cellctl.report import write_report
from cellctl.runtime.scan.clock import AcceleratedClock, Clock, VirtualClock
from cellctl.runtime.sim.simulate import milp_or_no_plan, simulate


@click.command()
@click.argument("cell", type=click.Path(dir_okay=False))
@click.option("--scenario", "scenario_path", type=click.Path(dir_okay=False),
              help="Scenario TOML (DESIGN §5): real durations, messages, robot failures.")
@click.option("--no-reschedule", is_flag=True, help="Keep the level barrier: no Reschedule.")
@click.option("--virtual-time", is_flag=True,
              help="Discrete-event virtual time (the default without --speed).")
@click.option("--speed", type=float, default=None,
              help="Run on a real clock accelerated X times instead of virtual time.")
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object on stdout.")
@click.option("--report", "report_dir", type=click.Path(file_okay=False),
              help="Write sim.json, the charts and index.html here.")
@click.option("--screen", "screen_port", type=click.IntRange(1, 65535), is_flag=False,
              flag_value=8080, default=None, metavar="[PORT]",
              help="Serve the operator screen on 127.0.0.1:PORT (default 8080); the shift runs "
                   "in real time unless --speed says otherwise.")
@click.option("--opcua", "opcua_port", type=click.IntRange(1, 65535), is_flag=False,
              flag_value=4840, default=None,
              help="Serve OPC UA on 127.0.0.1:PORT (default 4840), anonymous observer; "
                   "the shift runs in real time unless --speed says otherwise.")
def sim(cell: str, scenario_path: str | None, no_reschedule: bool, virtual_time: bool,
        speed: float | None, as_json: bool, report_dir: str | None,
        screen_port: int | None, opcua_port: int | None) -> None:
    """Run the shift of CELL on the simulated cell."""
    json_errors(as_json)
    c = cell_or_exit(cell)
    if not c.shift:
        fail_input(f"{cell}: shift.jobs is empty: nothing to simulate")
    scenario = scenario_or_exit(scenario_path or None, c)
    if virtual_time and speed is not None:
        fail_input("--virtual-time and --speed exclude each other")
    if speed is not None and not speed > 0:
        fail_input(f"--speed must be > 0, got {speed}")
    if screen_port is not None and virtual_time:
        fail_input("--screen needs a clock a person can follow: not with --virtual-time")
    if opcua_port is not None and virtual_time:
        fail_input("--opcua needs a real clock (values carry wall time): not with "
                   "--virtual-time")
    if (screen_port is not None or opcua_port is not None) and speed is None:
        speed = 1.0
    clock: Clock = VirtualClock() if speed is None else AcceleratedClock(speed)
    screen = None
    if screen_port is not None:
        from cellctl.runtime.faces.screen import ScreenConfigError, ScreenServer

        screen = ScreenServer("127.0.0.1", screen_port)
        try:
            screen.start()
        except ScreenConfigError as e:
            fail_input(str(e))
    face = None
    if opcua_port is not None:
        from cellctl.runtime.faces.opcua_config import OpcuaConfigError, PlantFace

        try:
            face = PlantFace(c, opcua_port)
        except OpcuaConfigError as e:
            fail_input(str(e))
    try:
        run = simulate(c, scenario, planner=milp_or_no_plan, reschedule=not no_reschedule,
                       clock=clock, screen=screen, attach=face.attach if face else None)
    finally:
        if screen is not None:
            screen.close()
        if face is not None:
            face.close()
    show_shift(c, run.result, report_dir, as_json)
    sys.exit(0 if run.ok else 1)


def show_shift(cell: Cell, result: dict[str, Any], report_dir: str | None,
               as_json: bool) -> None:
    """A shift (sim's or a journal's): its report written, then its JSON or its summary."""
    if report_dir:
        write_report(Path(report_dir), cell, result)
    if as_json:
        print_json(result)
    else:
        _summary(result)


def _summary(result: dict[str, Any]) -> None:
    for j in result["jobs"]:
        click.echo(f"{j['job']}: plan {j['plan']['status']}, makespan {j['makespan']:g} s, "
                   f"idle human {j['idle']['human']:g} s robot {j['idle']['robot']:g} s, "
                   + ", ".join(f"{k}={v:.3g}" for k, v in j["metrics"].items()))
        for m in j["messages"]:
            click.echo(f"  {m['time']:8.2f}  {m['source']} {m['message']} {m['task']}: "
                       f"{m['result']} — {m['reason']}")
        for e in j["timeline"]:
            if e["outcome"] == "pause" and e.get("reason") and e["end"] is not None:
                click.echo(f"  {e['start']:8.2f}  rest until {e['end']:g} s — {e['reason']}")
        if "fault" in j:
            click.echo(f"  FAULT: {j['fault']}")
    s = result["shift"]
    click.echo(f"shift: makespan {s['makespan']:g} s, "
               + ", ".join(f"{k}={v:.3g}" for k, v in s["metrics"].items()))


COMMANDS = [sim]
