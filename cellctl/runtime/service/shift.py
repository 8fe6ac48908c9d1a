"""The controller as a service (DESIGN §6 `cellctl run`, §8): open, check, run, stay up, stop.

It opens the journal (a journal of another cell, of a newer schema, locked or corrupt: bad
input, nothing written), starts the I/O threads and the planning worker, reports the start-up
checks as they pass (on stderr, and as systemd STATUS= lines), says READY=1, and runs the shift
— resumed where the journal left it after a crash. SIGTERM (systemd's stop) stops per
`[robot] on_stop`: finish the robot's task in hand, or abort it and home; the journal is
flushed. After the shift it stays up reporting the shift complete until stopped, or ends
(`exit_after_shift`). The command line (cellctl/commands/run.py) only reads its arguments,
turns a ServiceInputError into exit 2 and exits with the code `serve` returns.
"""

from __future__ import annotations

import signal
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cellctl import logs
from cellctl.core.levels import level_number
from cellctl.core.model import Cell


class ServiceInputError(Exception):
    """Bad input found while the service starts (the reason): nothing was run."""


@dataclass(frozen=True)
class ServiceOptions:
    """`cellctl run`'s choices (DESIGN §6)."""

    speed: float = 1.0
    exit_after_shift: bool = False
    startup_timeout: float = 30.0
    reschedule: bool = True
    new_shift: bool = False


def journal_path(cell: Cell) -> Path:
    """`[journal] path`, relative to the cell file's folder."""
    raw = Path(str((cell.journal or {})["path"]))
    if not raw.is_absolute() and cell.path is not None:
        raw = Path(cell.path).parent / raw
    return raw


def serve(c: Cell, opts: ServiceOptions, *, echo: Callable[[str], None],
          show: Callable[[dict[str, Any]], None] | None = None) -> int:
    """Run the shift of `c` as the service does; the exit code (0: complete or stopped, 1:
    ended in fault with `exit_after_shift`). `echo` says a line on stderr, `show` prints the
    shift's result (sim --json shape) at its end."""
    from cellctl.runtime.faces.opcua_config import OpcuaConfigError, server_config, start_server
    from cellctl.runtime.faces.screen import ScreenConfigError
    from cellctl.runtime.service.controller import Controller, StartupError, StoppedAtStartup
    from cellctl.runtime.service.journal import Journal, JournalError
    from cellctl.runtime.service.notify import Notifier, Watchdog

    plant = None
    if c.opcua is not None:  # checked before anything is opened (exit 2, nothing written)
        try:
            plant = server_config(c, journal_path(c))
        except OpcuaConfigError as e:
            raise ServiceInputError(str(e)) from None
    try:
        journal = Journal.open(journal_path(c), c)
    except JournalError as e:
        raise ServiceInputError(str(e)) from None
    notify = Notifier()
    watchdog = Watchdog(notify)

    def say(text: str) -> None:
        echo(f"cellctl run: {text}")
        notify.status(text)

    try:
        ctl = Controller(c, speed=opts.speed, journal=journal, reschedule=opts.reschedule)
    except (ScreenConfigError, ValueError) as e:  # a token file, a key map the EDS lacks
        journal.close()
        raise ServiceInputError(str(e)) from None
    except Exception:
        journal.close()
        raise
    if plant is not None and ctl.resume is None and (
            (ctl.complete and not opts.new_shift) or not c.shift):
        ctl.waiting = True  # the plant starts the next shift (StartShift)
    ctl.runner.serve = plant is not None and not opts.exit_after_shift
    if ctl.complete and not opts.new_shift and plant is None:  # the shift must not run twice
        result = ctl.result()
        journal.close()
        fault = result["shift"].get("fault")
        say(f"the journal's shift is complete ({len(result['jobs'])} jobs"
            + (f", ended in fault: {fault}" if fault else "") + "); --new-shift starts the next")
        if show is not None:
            show(result)
        notify.ready("shift complete (journal)")
        if not opts.exit_after_shift:
            stay_up(notify, "shift complete (journal)")
        return 0
    stop_mode = str((c.robot or {}).get("on_stop", "finish"))
    signal.signal(signal.SIGTERM, lambda *_: ctl.stop(stop_mode))
    signal.signal(signal.SIGINT, lambda *_: ctl.stop(stop_mode))
    server = None
    try:
        if plant is not None:
            try:
                server = start_server(ctl.cell, ctl.board, ctl.inbox, plant)
            except OpcuaConfigError as e:
                raise ServiceInputError(str(e)) from None
        if ctl.resume is not None:
            r = ctl.resume
            say(f"resuming the shift at job {ctl.cell.shift[r.position]} "
                f"(position {r.position + 1})")
        try:
            ctl.start_io()
        except ScreenConfigError as e:
            raise ServiceInputError(str(e)) from None
        notify.ready("buses and journal up; start-up checks")  # READY=1 (DESIGN §8)

        def check(name: str, ok: bool, why: str) -> None:
            if name.startswith("waiting: "):
                say(f"{name}: {why}")
            else:
                say(f"start-up check {'passed' if ok else 'FAILED'}: {name}"
                    + (f": {why}" if why else ""))

        try:
            ctl.start(opts.startup_timeout, check, tick=lambda: watchdog.kick(True))
        except StartupError as e:
            raise ServiceInputError(str(e)) from None
        except StoppedAtStartup as e:  # nothing commanded yet: the robot is as it was
            notify.stopping("stopped before the shift started")
            say(f"{e} (SIGTERM): nothing started, journal flushed")
            return 0
        ctl.on_scan.append(status_hook(ctl, notify, watchdog))
        say("waiting for the plant's StartShift (OPC UA)" if ctl.waiting
            else "running the shift")
        result = ctl.run()
        fault = result["shift"].get("fault")
        if not ctl.runner.stopped:
            say(f"shift ended in fault: {fault}" if fault else "shift complete")
            if show is not None:
                show(result)
            if not opts.exit_after_shift:  # the panel keeps its heartbeat and last display
                stay_up(notify, "shift ended in fault" if fault else "shift complete")
    finally:
        ctl.close()
        if server is not None:
            server.stop()
    if ctl.runner.stopped:
        notify.stopping("stopped: robot safe, journal flushed")
        say("stopped (SIGTERM): robot safe, journal flushed")
        return 0
    return 1 if fault and opts.exit_after_shift else 0  # stayed up: stopped by SIGTERM


def status_hook(ctl: Any, notify: Any, watchdog: Any) -> Callable[[float], None]:
    """Each scan: STATUS= what the cell does; WATCHDOG=1 only while scans keep their
    deadlines (a scan that started a period late, or an overrun, withholds it)."""
    period = ctl.runner.period
    stats = ctl.runner.stats
    seen: dict[str, Any] = {"overruns": 0}
    limit = notify.watchdog_interval_s or 10.0  # an I/O thread dead longer: no pings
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


def stay_up(notify: Any, text: str) -> None:
    """After the shift: keep reporting `text` (and the watchdog) until SIGTERM or SIGINT."""
    stop = {"now": False}
    signal.signal(signal.SIGTERM, lambda *_: stop.update(now=True))
    signal.signal(signal.SIGINT, lambda *_: stop.update(now=True))
    while not stop["now"]:
        notify.status(text)
        notify.watchdog()
        time.sleep(0.2)
    notify.stopping(text)
