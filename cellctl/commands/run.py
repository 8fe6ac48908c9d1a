"""`cellctl run CELL`: the controller as a service (DESIGN §6, §8) — and `cellctl report`.

`run` needs the cell file's `[robot]`, `[panel]` and `[journal]`; it opens the journal (a
journal of another cell, of a newer schema, locked or corrupt: exit 2 with the reason, nothing
written), starts the I/O threads and the planning worker, reports the start-up checks as they
pass (on stderr, and as systemd STATUS= lines), says READY=1, and runs the shift — resumed
where the journal left it after a crash. SIGTERM (systemd's stop) stops per `[robot] on_stop`:
finish the robot's task in hand, or abort it and home; the journal is flushed, exit 0. After
the shift it stays up reporting the shift complete until stopped, or exits
(`--exit-after-shift`: 0 when the shift completed, 1 when it ended in fault).
"""

from __future__ import annotations

import signal
import sys
import time
from pathlib import Path
from typing import Any

import click

from cellctl.commands.common import cell_or_exit, fail_input, json_errors, print_json
from cellctl.core.levels import level_number
from cellctl.core.model import Cell


def _journal_path(cell: Cell) -> Path:
    raw = Path(str((cell.journal or {})["path"]))
    if not raw.is_absolute() and cell.path is not None:
        raw = Path(cell.path).parent / raw
    return raw


@click.command()
@click.argument("cell", type=click.Path(dir_okay=False))
@click.option("--speed", type=float, default=1.0, show_default=True,
              help="Run the cell clock X times faster than real time (simulated cells only).")
@click.option("--exit-after-shift", is_flag=True,
              help="Exit when the shift is over (0 complete, 1 fault) instead of staying up.")
@click.option("--startup-timeout", type=float, default=30.0, show_default=True,
              help="Seconds the start-up checks may take before exit 2 with the reason "
                   "(0: wait for ever, reporting why; the systemd unit's choice).")
@click.option("--no-reschedule", is_flag=True, help="Keep the level barrier: no Reschedule.")
@click.option("--new-shift", is_flag=True,
              help="Start a new shift when the journal's last one is complete (without it, "
                   "a complete shift is reported, never run again).")
@click.option("--json", "as_json", is_flag=True,
              help="With --exit-after-shift: print the shift (sim --json shape) at the end.")
def run(cell: str, speed: float, exit_after_shift: bool, startup_timeout: float,
        no_reschedule: bool, new_shift: bool, as_json: bool) -> None:
    """Run the shift of CELL against the robot and the panel it names."""
    json_errors(as_json)
    c = cell_or_exit(cell)
    missing = [s for s in ("robot", "panel", "journal") if getattr(c, s) is None]
    if missing:
        fail_input(f"{cell}: `cellctl run` needs the section(s) "
                   + ", ".join(f"[{s}]" for s in missing))
    if not speed > 0:
        fail_input(f"--speed must be > 0, got {speed}")
    if "path" not in (c.journal or {}):
        fail_input(f"{cell}: journal.path: missing (where the journal is kept)")
    from cellctl.runtime.service.controller import Controller, StartupError, StoppedAtStartup
    from cellctl.runtime.service.journal import Journal, JournalError
    from cellctl.runtime.service.notify import Notifier, Watchdog

    plant = None
    if c.opcua is not None:  # checked before anything is opened (exit 2, nothing written)
        from cellctl.commands.opcua import server_config

        plant = server_config(c, _journal_path(c))
    try:
        journal = Journal.open(_journal_path(c), c)
    except JournalError as e:
        fail_input(str(e))
    notify = Notifier()
    watchdog = Watchdog(notify)

    def say(text: str) -> None:
        click.echo(f"cellctl run: {text}", err=True)
        notify.status(text)

    from cellctl.runtime.faces.screen import ScreenConfigError

    try:
        ctl = Controller(c, speed=speed, journal=journal, reschedule=not no_reschedule)
    except (ScreenConfigError, ValueError) as e:  # a token file, a key map the EDS lacks
        journal.close()
        fail_input(str(e))
    except Exception:
        journal.close()
        raise
    if plant is not None and ctl.resume is None and (
            (ctl.complete and not new_shift) or not c.shift):
        ctl.waiting = True  # the plant starts the next shift (StartShift)
    ctl.runner.serve = plant is not None and not exit_after_shift
    if ctl.complete and not new_shift and plant is None:  # the shift must not run twice
        result = ctl.result()
        journal.close()
        fault = result["shift"].get("fault")
        say(f"the journal's shift is complete ({len(result['jobs'])} jobs"
            + (f", ended in fault: {fault}" if fault else "") + "); --new-shift starts the next")
        if as_json:
            print_json(result)
        notify.ready("shift complete (journal)")
        if not exit_after_shift:
            _stay_up(notify, "shift complete (journal)")
        sys.exit(0)
    stop_mode = str((c.robot or {}).get("on_stop", "finish"))
    signal.signal(signal.SIGTERM, lambda *_: ctl.stop(stop_mode))
    signal.signal(signal.SIGINT, lambda *_: ctl.stop(stop_mode))
    server = None
    try:
        if plant is not None:
            from cellctl.commands.opcua import start_server

            server = start_server(ctl.cell, ctl.board, ctl.inbox, plant)
        if ctl.resume is not None:
            r = ctl.resume
            say(f"resuming the shift at job {ctl.cell.shift[r.position]} "
                f"(position {r.position + 1})")
        try:
            ctl.start_io()
        except ScreenConfigError as e:
            fail_input(str(e))
        notify.ready("buses and journal up; start-up checks")  # READY=1 (DESIGN §8)

        def check(name: str, ok: bool, why: str) -> None:
            if name.startswith("waiting: "):
                say(f"{name}: {why}")
            else:
                say(f"start-up check {'passed' if ok else 'FAILED'}: {name}"
                    + (f": {why}" if why else ""))

        try:
            ctl.start(startup_timeout, check, tick=lambda: watchdog.kick(True))
        except StartupError as e:
            fail_input(str(e))
        except StoppedAtStartup as e:  # nothing commanded yet: the robot is as it was
            notify.stopping("stopped before the shift started")
            say(f"{e} (SIGTERM): nothing started, journal flushed")
            sys.exit(0)
        ctl.on_scan.append(_status_hook(ctl, notify, watchdog))
        say("waiting for the plant's StartShift (OPC UA)" if ctl.waiting
            else "running the shift")
        result = ctl.run()
        fault = result["shift"].get("fault")
        if not ctl.runner.stopped:
            say(f"shift ended in fault: {fault}" if fault else "shift complete")
            if as_json:
                print_json(result)
            if not exit_after_shift:  # the panel keeps its heartbeat and last display
                _stay_up(notify, "shift ended in fault" if fault else "shift complete")
    finally:
        ctl.close()
        if server is not None:
            server.stop()
    if ctl.runner.stopped:
        notify.stopping("stopped: robot safe, journal flushed")
        say("stopped (SIGTERM): robot safe, journal flushed")
        sys.exit(0)
    sys.exit(1 if fault and exit_after_shift else 0)  # stayed up: stopped by SIGTERM


def _status_hook(ctl: Any, notify: Any, watchdog: Any) -> Any:
    """Each scan: STATUS= what the cell does; WATCHDOG=1 only while scans keep their
    deadlines (a scan that started a period late, or an overrun, withholds it)."""
    period = ctl.runner.period
    stats = ctl.runner.stats
    seen: dict[str, Any] = {"overruns": 0}
    limit = notify.watchdog_interval_s or 10.0  # an I/O thread dead longer: no pings
    from cellctl import logs

    say_log = logs.get_logger("cellctl.run")

    def hook(now: float) -> None:
        chart = ctl.runner.cellchart
        lv = "" if chart.level is None else f" level {level_number(chart.level)}"
        why = f" ({ctl.world.robot_reason})" if ctl.world.robot_reason else ""
        notify.status(f"{chart.display}: job {chart.job or '-'}{lv}{why}")
        if ctl.journal_fault:
            notify.status(f"{chart.display}: job {chart.job or '-'}{lv} ({ctl.journal_fault})")
        late = stats.lateness[-1] if stats.lateness else 0.0
        on_time = late <= period and stats.overruns == seen["overruns"]
        seen["overruns"] = stats.overruns
        stalled = ctl.world.io_stalled(limit)
        if stalled and not seen.get("stalled"):
            say_log.error("I/O thread stalled: watchdog pings stop", reason=stalled)
        seen["stalled"] = bool(stalled)
        watchdog.kick(on_time and not stalled)

    return hook


def _stay_up(notify: Any, text: str) -> None:
    stop = {"now": False}
    signal.signal(signal.SIGTERM, lambda *_: stop.update(now=True))
    signal.signal(signal.SIGINT, lambda *_: stop.update(now=True))
    while not stop["now"]:
        notify.status(text)
        notify.watchdog()
        time.sleep(0.2)
    notify.stopping(text)


@click.command()
@click.argument("journal", type=click.Path(dir_okay=False))
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object on stdout.")
@click.option("--out", "out_dir", type=click.Path(file_okay=False),
              help="Write sim.json, the charts and index.html here.")
@click.option("--cell", "cell_path", type=click.Path(dir_okay=False),
              help="The cell file (default: the one the journal was written with).")
@click.option("--shift", "shift", type=click.IntRange(min=1), default=None,
              help="The shift to report, numbered from 1 (default: the last); an archive "
                   "beside the journal holds the older ones.")
def report(journal: str, as_json: bool, out_dir: str | None, cell_path: str | None,
           shift: int | None) -> None:
    """The shift recorded in JOURNAL (or an archive of it), in the `sim --json` shape
    (read-only)."""
    json_errors(as_json)
    from cellctl.commands.sim import _summary
    from cellctl.report import write_report
    from cellctl.runtime.service.journal import JournalError, read_journal
    from cellctl.runtime.service.record import Recorder

    try:
        meta, records = read_journal(journal, shift, check=True)
    except JournalError as e:
        fail_input(str(e))
    start = next((r for r in records if r["kind"] == "shift_started"), {})
    path = cell_path or start.get("cell_path")
    if path is None:
        fail_input(f"{journal}: the journal does not name its cell file; give --cell")
    c = cell_or_exit(path)
    rec = Recorder(c)
    for r in records:
        rec.apply(r)
    result = rec.result(rec.last_t)
    result["journal"] = {"cell": meta.cell_name, "records": len(records),
                         "shift": records[0].get("_shift") if records else shift,
                         "complete": rec.ended, "stops": sum(r["kind"] == "stopped"
                                                             for r in records)}
    if out_dir:
        write_report(Path(out_dir), c, result)
    if as_json:
        print_json(result)
    else:
        _summary(result)


COMMANDS = [run, report]
