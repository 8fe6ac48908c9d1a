"""`cellctl demo`: the paper's cell and scenarios on the simulated cell over real sockets.

Each run starts the simulated CAN hub, UR10e and operator as processes on loopback, runs the
shift with the controller on the buses (accelerated), and stops them again; a live view shows
what the controller does meanwhile. monitorH follows the simulated operator's wrists with
OE-DTW over the UDP wrist stream (templates from the motion model, written into the report).
With and without rescheduling is then judged the study's way — paired seeded virtual-time
shifts with the human slower than nominal — since one pair of runs proves nothing. The report
holds each run's `sim.json` and Gantt charts, the job quality over the shift, the paired study
and an `index.html` that shows them all.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path
from typing import Any

import click

from cellctl.commands.common import cell_or_exit, fail_input, json_errors, print_json
from cellctl.commands.demo_report import write_demo_report
from cellctl.commands.demo_view import LiveView
from cellctl.core.scenario import load_scenario
from cellctl.examples import EXAMPLES  # noqa: E402 - package data, also in a wheel
from cellctl.report.html import fmt
from cellctl.report.write import draw_run
from cellctl.study.demo import DEMO_POLICIES, paired_study

RUNS = (  # name, scenario file, reschedule
    ("t5_slow", "t5_slow.toml", True),
    ("t5_slow_no_reschedule", "t5_slow.toml", False),
    ("delegate_reassign", "delegate_reassign.toml", True),
)
QUICK_RUNS = RUNS[:1]
QUICK_SPEED = 30.0


@click.command()
@click.option("--speed", type=click.FloatRange(min=1, max=50), default=None,
              help="Cell seconds per wall second [default: 10, --quick: 30].")
@click.option("--quick", is_flag=True,
              help="One run (T5 slow, with Reschedule) at x30 and a 10-shift study.")
@click.option("--shifts", type=click.IntRange(min=2), default=None,
              help="Paired study shifts (humans slower) [default: 40, --quick: 10].")
@click.option("--out", "out_dir", type=click.Path(file_okay=False), default="demo-report",
              show_default=True, help="Directory for the report.")
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object on stdout.")
@click.option("--screen", "screen_port", type=click.IntRange(1, 65535), is_flag=False,
              flag_value=8080, default=None, metavar="[PORT]",
              help="Serve the operator screen on 127.0.0.1:PORT (default 8080) while the "
                   "shifts run.")
@click.option("--opcua", "opcua_port", type=click.IntRange(1, 65535), is_flag=False,
              flag_value=4840, default=None,
              help="Serve OPC UA on 127.0.0.1:PORT (default 4840), anonymous observer.")
def demo(speed: float | None, quick: bool, shifts: int | None, out_dir: str,
         as_json: bool, screen_port: int | None, opcua_port: int | None) -> None:
    """Run the paper's cell and scenarios over the simulated buses and write a report."""
    from cellctl.runtime.sim.buscell import BusCellError, run_shift

    json_errors(as_json)
    paper = EXAMPLES / "paper_cell.toml"
    if not paper.exists():
        fail_input(f"the paper's cell is not here: {paper} (run from a source checkout)")
    speed = speed or (QUICK_SPEED if quick else 10.0)
    shifts = shifts or (10 if quick else 40)
    out = Path(out_dir)
    from cellctl.runtime.sim.oedtw_cell import oedtw_cell

    try:
        cell_path = oedtw_cell(paper, out / "cell")
    except ValueError as e:
        fail_input(str(e))
    cell = cell_or_exit(str(cell_path))
    summary: dict[str, Any] = {"speed": speed, "quick": quick, "report": str(out), "runs": []}
    results: list[tuple[str, dict[str, Any]]] = []
    tty = sys.stdout.isatty() and not as_json
    view = LiveView(cell, emit=(lambda _: None) if tty or as_json else click.echo)
    live = _live(view) if tty else None
    board = server = None
    if opcua_port is not None:  # one server over the runs, each run's snapshot on its board
        from cellctl.commands.opcua import start_server
        from cellctl.runtime.faces.cell_snapshot import SnapshotBoard
        from cellctl.runtime.faces.opcua_config import sim_config
        from cellctl.runtime.ports.plant import PlantInbox

        board = SnapshotBoard()
        server = start_server(cell, board, PlantInbox(), sim_config(cell, opcua_port))
    try:
        for name, scen_file, reschedule in (QUICK_RUNS if quick else RUNS):
            scen_path = EXAMPLES / "scenarios" / scen_file
            scenario = load_scenario(scen_path, cell)
            view.start_run(f"{name} ({'with' if reschedule else 'without'} Reschedule, "
                           f"x{speed:g})")
            t0 = time.monotonic()
            try:
                result = run_shift(cell, cell_path, scenario, scen_path, speed=speed,
                                   reschedule=reschedule, log_dir=out / name / "logs",
                                   observer=view.observe, screen_port=screen_port,
                                   board=board)
            except BusCellError as e:
                fail_input(str(e))
            view.finish(result)
            draw_run(out / name, cell, result)
            results.append((name, result))
            summary["runs"].append(_row(name, reschedule, result, time.monotonic() - t0))
        view.start_run("paired study", f"{shifts} shifts x {len(DEMO_POLICIES)} policies in "
                       "virtual time, humans slower than nominal")
        t0 = time.monotonic()
        summary["study"] = paired_study(cell_or_exit(str(paper)), shifts, out)
        summary["study"]["wall_s"] = round(time.monotonic() - t0, 1)
    finally:
        if live is not None:
            live.stop()
        if server is not None:
            server.stop()
    index = write_demo_report(out, cell, results, summary)
    summary["index"] = str(index)
    (out / "summary.json").write_text(json.dumps(summary, indent=2), encoding="utf-8")
    if as_json:
        print_json(summary)
    else:
        _print_summary(cell, results, summary, tty)
        click.echo(f"report: {index}")
    sys.exit(0 if all(r["ok"] for r in summary["runs"]) else 1)


def _live(view: LiveView) -> Any:
    from rich.live import Live

    live = Live(get_renderable=view.render, refresh_per_second=8, transient=True)
    live.start()
    return live


def _row(name: str, reschedule: bool, result: dict[str, Any], wall: float) -> dict[str, Any]:
    return {
        "name": name, "reschedule": reschedule, "ok": "fault" not in result["shift"],
        "wall_s": round(wall, 1), "shift_makespan": result["shift"]["makespan"],
        "jobs": [{"job": j["job"], "makespan": j["makespan"], "idle": j["idle"],
                  "metrics": j["metrics"], "plan_cycle_time": j["plan"].get("cycle_time"),
                  "solve_time_s": j["plan"].get("solve_time_s"),
                  "messages": [f"{m['message']} {m['task']}: {m['result']}"
                               for m in j["messages"]]} for j in result["jobs"]],
        "shift_metrics": result["shift"]["metrics"], "bus": result.get("bus", {}),
        "fault": result["shift"].get("fault"),
    }


def _print_summary(cell: Any, results: list[tuple[str, dict[str, Any]]],
                   summary: dict[str, Any], tty: bool) -> None:
    from cellctl.report.write import JOB_HEADERS, STUDY_HEADERS, job_rows, study_rows

    short_job = ("run", "job", "c", "makespan", "idle H", "idle R", "quality / bound",
                 "MILP ms", "messages")
    short_study = ("group", "policy", "n", "mean", "p5", "p95", "Δ mean", "Δ p5", "Δ p95",
                   "slower", "closed")

    rows = [r for name, res in results for r in job_rows(name, cell, res)]
    st = summary["study"]
    srows = study_rows(st["groups"], st["policies"])
    if tty:
        from rich import box
        from rich.console import Console
        from rich.table import Table

        console = Console()
        for title, headers, body in (
                ("runs over the simulated buses (cell s; c: the plan's cycle time)",
                 short_job, rows),
                (f"paired study, {st['shifts']} shifts (makespan s; Δ: vs off, paired)",
                 short_study, srows)):
            t = Table(title=title, box=box.SIMPLE_HEAD, pad_edge=False)
            for h in headers:
                t.add_column(h)
            for r in body:
                t.add_row(*(fmt(v) for v in r))
            console.print(t)
        return
    for headers, body in ((JOB_HEADERS, rows), (STUDY_HEADERS, srows)):
        text = [[str(h) for h in headers]] + [[fmt(v) for v in r] for r in body]
        widths = [max(len(r[i]) for r in text) for i in range(len(headers))]
        for r in text:
            click.echo("  ".join(v.ljust(w) for v, w in zip(r, widths, strict=True)))
        click.echo("")


COMMANDS = [demo]
