"""Checks of the cell file's hardware sections: [robot], [panel], [journal], monitoring.stream.

Only `cellctl run` and the simulators use these sections, but a wrong value there must fail
`cellctl validate` with its key path rather than a traceback when the cell starts. Keys of
[panel] not listed here go to python-can's Bus as they are, so only their types are checked.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any
from urllib.parse import urlsplit

from cellctl.core.cellfile_panel import check_profile

if TYPE_CHECKING:
    from cellctl.core.cellfile_checker import Checker

PORT = (1, 65535)
HEARTBEAT_TIMEOUT_MS = (100.0, 60_000.0)
COMMIT_TIMEOUT_MS = (100.0, 60_000.0)
KEEP_SHIFTS = (1, 1_000_000)
# a robot program is a .urp file name on the robot: no path, no control character (it goes
# into the Dashboard's `load` line: a newline would be a second Dashboard command)
_PROGRAM_NAME = re.compile(r"[^\x00-\x1f\x7f/\\]{1,251}\.urp")
# what the controller may do at the robot's Dashboard, each default false (DESIGN §4, §7.1)
ROBOT_PERMISSIONS = ("autoplay", "auto_unlock", "auto_power_on")
SCREEN_KEYS = {"bind", "port", "token_file"}


def check_hardware(ck: Checker, robot: Mapping[str, Any] | None,
                   panel: Mapping[str, Any] | None, journal: Mapping[str, Any] | None,
                   stream: str | None, screen: Mapping[str, Any] | None = None,
                   base: Path | None = None) -> None:
    if robot is not None:
        _robot(ck, robot)
    if panel is not None:
        _panel(ck, panel)
        check_profile(ck, panel, base)
    if screen is not None:
        ck.string(screen, "bind", "screen", None)
        ck.integer(screen, "port", "screen", *PORT)
        ck.string(screen, "token_file", "screen", None)
    if journal is not None:
        _journal(ck, journal)
    if stream is not None:
        _stream(ck, stream)


def _robot(ck: Checker, t: Mapping[str, Any]) -> None:
    for key in ("host", "program", "on_stop"):
        ck.string(t, key, "robot", None)
    for key in ("modbus_port", "dashboard_port"):
        ck.integer(t, key, "robot", *PORT)
    ck.integer(t, "home_program", "robot", 1, 65535)
    ck.integer(t, "unit_id", "robot", 0, 255)
    ck.number(t, "home_time", "robot", positive=True, hi=86_400.0)
    program = t.get("program")
    if isinstance(program, str) and not _PROGRAM_NAME.fullmatch(program):
        ck.bad("robot.program", f"must be a program file name ending .urp (no path, no "
               f"control character: it goes into the Dashboard's `load` line), got "
               f"{program!r}")
    ck.number(t, "timeout_factor", "robot", positive=True)
    ck.number(t, "timeout_margin_s", "robot", nonnegative=True)
    if t.get("on_stop", "finish") not in ("finish", "abort"):
        ck.bad("robot.on_stop", f"must be \"finish\" or \"abort\", got {t['on_stop']!r}")
    for key in ROBOT_PERMISSIONS:  # DESIGN §7.1's recovery policy: a person decides unless
        _flag(ck, t, key, "robot")  # the cell says otherwise
    ck.integer(t, "pc_watchdog_ms", "robot", 0, 60_000)  # 0: the script's watchdog is off
    ck.number(t, "dashboard_timeout_s", "robot", positive=True)


def _flag(ck: Checker, t: Mapping[str, Any], key: str, where: str) -> None:
    if key in t and not isinstance(t[key], bool):
        ck.bad(f"{where}.{key}", f"must be true or false, got {t[key]!r}")


def _panel(ck: Checker, t: Mapping[str, Any]) -> None:
    ck.string(t, "interface", "panel", None)
    ck.string(t, "host", "panel", None)
    if "channel" in t and (isinstance(t["channel"], bool)
                           or not isinstance(t["channel"], str | int)):
        ck.bad("panel.channel", f"must be a string or an integer, got {t['channel']!r}")
    ck.integer(t, "port", "panel", *PORT)
    ck.integer(t, "node_id", "panel", 1, 127)
    ck.integer(t, "controller_node", "panel", 1, 127)
    ck.number(t, "heartbeat_timeout_ms", "panel", positive=True, lo=HEARTBEAT_TIMEOUT_MS[0],
              hi=HEARTBEAT_TIMEOUT_MS[1])
    _flag(ck, t, "sdo_setup", "panel")  # set the panel's 0x1016/0x1017 over SDO at start-up


def _journal(ck: Checker, t: Mapping[str, Any]) -> None:
    """[journal]: where it is, the free space it needs, how many shifts stay live (DESIGN §8)."""
    ck.string(t, "path", "journal", None)
    ck.number(t, "min_free_mb", "journal", nonnegative=True)
    ck.integer(t, "keep_shifts", "journal", *KEEP_SHIFTS)
    ck.number(t, "commit_timeout_ms", "journal", positive=True, lo=COMMIT_TIMEOUT_MS[0],
              hi=COMMIT_TIMEOUT_MS[1])


def _stream(ck: Checker, url: str) -> None:
    _url(ck, "monitoring.stream", url, "udp")


def _url(ck: Checker, key: str, url: str, scheme: str) -> None:
    """`scheme://HOST:PORT`, the port 1..65535."""
    parts = urlsplit(url)
    try:
        port = parts.port
    except ValueError:
        port = None
    if parts.scheme != scheme or not parts.hostname or port is None or port < 1:
        ck.bad(key, f"must be {scheme}://HOST:PORT, got {url!r}")


def check_opcua(ck: Checker, t: Mapping[str, Any]) -> None:
    """`[opcua]` (DESIGN §4, §12): an opc.tcp endpoint with a port, the users file and the
    pki folder as strings, `anonymous` a flag."""
    for key in ("users_file", "pki"):
        ck.string(t, key, "opcua", None)
    _flag(ck, t, "anonymous", "opcua")
    url = t.get("endpoint", "opc.tcp://127.0.0.1:4840")
    if not isinstance(url, str):
        ck.bad("opcua.endpoint", f"must be a string, got {url!r}")
        return
    _url(ck, "opcua.endpoint", url, "opc.tcp")
