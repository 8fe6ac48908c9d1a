"""`cellctl opcua-user FILE NAME --role R`, and the OPC UA server as `run`, `sim`, `demo` start it.

`server_config` reads `[opcua]` (DESIGN §4, §12): the endpoint (127.0.0.1:4840 by default),
the users file (refused when others may read it: it holds the password hashes), `anonymous`
(without a users file the only way in, else `run` refuses to start), the pki folder (default
`pki/` beside the journal). `sim --opcua [PORT]` and `demo --opcua [PORT]` serve on 127.0.0.1
with an anonymous observer (and a None-security endpoint: a simulation on loopback).
"""

from __future__ import annotations

import os
import stat
import sys
from pathlib import Path
from typing import Any

import click

from cellctl import __version__
from cellctl.commands.common import fail_input
from cellctl.core.model import Cell

DEFAULT_ENDPOINT = "opc.tcp://127.0.0.1:4840"


def _beside(cell: Cell, raw: str) -> Path:
    p = Path(raw)
    return p if p.is_absolute() or cell.path is None else Path(cell.path).parent / p


def server_config(cell: Cell, journal_path: Path | None) -> Any:
    """The server's configuration from `[opcua]`; bad input exits 2 with the reason."""
    from cellctl.runtime.faces.opcua_server import ServerConfig
    from cellctl.runtime.faces.opcua_users import CellUsers, UsersFileError, load_users
    from cellctl.runtime.service.journal import cell_digest

    t = cell.opcua or {}
    where = f"{cell.path or '<cell>'}: opcua"
    anonymous = bool(t.get("anonymous", False))
    accounts = {}
    if "users_file" in t:
        users_file = _beside(cell, str(t["users_file"]))
        try:
            mode = users_file.stat().st_mode
        except OSError as e:
            fail_input(f"{where}.users_file: {users_file}: {e.strerror or e}")
        if mode & (stat.S_IRWXG | stat.S_IRWXO):
            fail_input(f"{where}.users_file: {users_file} may be read by others (mode "
                       f"{stat.S_IMODE(mode):04o}): chmod 600, owned by the service user")
        try:
            accounts = load_users(users_file)
        except UsersFileError as e:
            fail_input(f"{where}.users_file: {e}")
    elif not anonymous:
        fail_input(f"{where}: no users_file: set users_file (user names, password hashes, "
                   "roles: cellctl opcua-user) or anonymous = true (read-only)")
    if "pki" in t:
        pki = _beside(cell, str(t["pki"]))
    elif journal_path is not None:
        pki = journal_path.parent / "pki"
    else:
        pki = _state_dir() / "pki"
    return ServerConfig(endpoint=str(t.get("endpoint", DEFAULT_ENDPOINT)),
                        users=CellUsers(accounts, anonymous), pki=pki,
                        digest=cell_digest(cell), version=__version__)


def sim_config(cell: Cell, port: int) -> Any:
    """`--opcua PORT` of sim and demo: 127.0.0.1, an anonymous observer, no users."""
    from cellctl.runtime.faces.opcua_server import ServerConfig
    from cellctl.runtime.faces.opcua_users import CellUsers
    from cellctl.runtime.service.journal import cell_digest

    t = cell.opcua or {}
    pki = _beside(cell, str(t["pki"])) if "pki" in t else _state_dir() / "pki"
    return ServerConfig(endpoint=f"opc.tcp://127.0.0.1:{port}", users=CellUsers({}, True),
                        pki=pki, open_endpoint=True, digest=cell_digest(cell),
                        version=__version__)


def _state_dir() -> Path:
    base = os.environ.get("XDG_STATE_HOME") or str(Path.home() / ".local" / "state")
    return Path(base) / "cellctl"


def start_server(cell: Cell, board: Any, inbox: Any, config: Any) -> Any:
    """The server up (its thread started, the endpoint bound), or exit 2 with the reason."""
    from cellctl.runtime.faces.opcua_server import OpcuaError, PlantServer

    server = PlantServer(cell, board, inbox, config)
    try:
        server.start()
    except OpcuaError as e:
        fail_input(str(e))
    click.echo(f"OPC UA: {config.endpoint}"
               + (" (anonymous observer)" if config.users.anonymous else ""), err=True)
    return server


@click.command("opcua-user")
@click.argument("file", type=click.Path(dir_okay=False))
@click.argument("name")
@click.option("--role", type=click.Choice(["observer", "operator"]), required=True,
              help="observer: browse, read, subscribe; operator: also the methods.")
def opcua_user(file: str, name: str, role: str) -> None:
    """Add or replace user NAME of the OPC UA server in FILE (the password from stdin)."""
    from cellctl.runtime.faces.opcua_users import UsersFileError, save_user

    if not name or any(c in name for c in '"\\\n'):
        fail_input(f"user name {name!r}: must be non-empty, without quotes or backslashes")
    password = sys.stdin.readline().rstrip("\r\n")
    if not password:
        fail_input("no password on stdin")
    try:
        save_user(file, name, role, password)
    except UsersFileError as e:
        fail_input(str(e))
    click.echo(f"{file}: user {name} ({role})", err=True)


COMMANDS = [opcua_user]
