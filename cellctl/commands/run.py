"""`cellctl run CELL`: the controller as a service (DESIGN §6, §8) — and `cellctl report`.

The command reads its arguments and the cell file; the service itself is
cellctl/runtime/service/shift.py (what follows is what it does), the report's replay of a
journal cellctl/runtime/service/record.py.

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

import sys

import click

from cellctl.commands.common import cell_or_exit, fail_input, json_errors, print_json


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
    from cellctl.runtime.service.shift import ServiceInputError, ServiceOptions, serve

    opts = ServiceOptions(speed=speed, exit_after_shift=exit_after_shift,
                          startup_timeout=startup_timeout, reschedule=not no_reschedule,
                          new_shift=new_shift)
    try:
        code = serve(c, opts, echo=lambda text: click.echo(text, err=True),
                     show=print_json if as_json else None)
    except ServiceInputError as e:
        fail_input(str(e))
    sys.exit(code)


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
    from cellctl.commands.sim import show_shift
    from cellctl.runtime.service.journal import JournalError, read_journal
    from cellctl.runtime.service.record import recorded_shift

    try:
        meta, records = read_journal(journal, shift, check=True)
    except JournalError as e:
        fail_input(str(e))
    start = next((r for r in records if r["kind"] == "shift_started"), {})
    path = cell_path or start.get("cell_path")
    if path is None:
        fail_input(f"{journal}: the journal does not name its cell file; give --cell")
    c = cell_or_exit(path)
    show_shift(c, recorded_shift(c, meta.cell_name, records, shift), out_dir, as_json)


COMMANDS = [run, report]
