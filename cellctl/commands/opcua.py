"""`cellctl opcua-user FILE NAME --role R`; the OPC UA server's start as the commands see it
(bad `[opcua]` input: exit 2 with the reason; the server itself: runtime/faces/opcua_config.py).
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import click

from cellctl.commands.common import fail_input
from cellctl.core.model import Cell


def server_config(cell: Cell, journal_path: Path | None) -> Any:
    """The server's configuration from `[opcua]`; bad input exits 2 with the reason."""
    from cellctl.runtime.faces.opcua_config import OpcuaConfigError
    from cellctl.runtime.faces.opcua_config import server_config as config

    try:
        return config(cell, journal_path)
    except OpcuaConfigError as e:
        fail_input(str(e))


def start_server(cell: Cell, board: Any, inbox: Any, config: Any) -> Any:
    """The server up (its thread started, the endpoint bound), or exit 2 with the reason."""
    from cellctl.runtime.faces.opcua_config import OpcuaConfigError
    from cellctl.runtime.faces.opcua_config import start_server as start

    try:
        return start(cell, board, inbox, config)
    except OpcuaConfigError as e:
        fail_input(str(e))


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
