"""The OPC UA server as `run`, `sim` and `demo` start it: its configuration, and the start.

`server_config` reads `[opcua]` (DESIGN §4, §12): the endpoint (127.0.0.1:4840 by default),
the users file (refused when others may read it: it holds the password hashes), `anonymous`
(without a users file the only way in, else `run` refuses to start), the pki folder (default
`pki/` beside the journal). `sim --opcua [PORT]` and `demo --opcua [PORT]` serve on 127.0.0.1
with an anonymous observer (and a None-security endpoint: a simulation on loopback). Bad input
is an OpcuaConfigError with the key path: the command exits 2 with it.
"""

from __future__ import annotations

import os
import stat
import sys
from pathlib import Path
from typing import Any

from cellctl import __version__
from cellctl.core.model import Cell


class OpcuaConfigError(ValueError):
    """`[opcua]` cannot be served as it is (the reason names the key), or the server did not
    start."""


DEFAULT_ENDPOINT = "opc.tcp://127.0.0.1:4840"


def _beside(cell: Cell, raw: str) -> Path:
    p = Path(raw)
    return p if p.is_absolute() or cell.path is None else Path(cell.path).parent / p


def server_config(cell: Cell, journal_path: Path | None) -> Any:
    """The server's configuration from `[opcua]`; bad input raises OpcuaConfigError."""
    from cellctl.core.digest import cell_digest
    from cellctl.runtime.faces.opcua_server import ServerConfig
    from cellctl.runtime.faces.opcua_users import CellUsers, UsersFileError, load_users

    t = cell.opcua or {}
    where = f"{cell.path or '<cell>'}: opcua"
    anonymous = bool(t.get("anonymous", False))
    accounts = {}
    if "users_file" in t:
        users_file = _beside(cell, str(t["users_file"]))
        try:
            mode = users_file.stat().st_mode
        except OSError as e:
            raise OpcuaConfigError(
                f"{where}.users_file: {users_file}: {e.strerror or e}") from None
        if mode & (stat.S_IRWXG | stat.S_IRWXO):
            raise OpcuaConfigError(
                f"{where}.users_file: {users_file} may be read by others (mode "
                f"{stat.S_IMODE(mode):04o}): chmod 600, owned by the service user")
        try:
            accounts = load_users(users_file)
        except UsersFileError as e:
            raise OpcuaConfigError(f"{where}.users_file: {e}") from None
    elif not anonymous:
        raise OpcuaConfigError(
            f"{where}: no users_file: set users_file (user names, password hashes, "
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
    from cellctl.core.digest import cell_digest
    from cellctl.runtime.faces.opcua_server import ServerConfig
    from cellctl.runtime.faces.opcua_users import CellUsers

    t = cell.opcua or {}
    pki = _beside(cell, str(t["pki"])) if "pki" in t else _state_dir() / "pki"
    return ServerConfig(endpoint=f"opc.tcp://127.0.0.1:{port}", users=CellUsers({}, True),
                        pki=pki, open_endpoint=True, digest=cell_digest(cell),
                        version=__version__)


def _state_dir() -> Path:
    base = os.environ.get("XDG_STATE_HOME") or str(Path.home() / ".local" / "state")
    return Path(base) / "cellctl"


def start_server(cell: Cell, board: Any, inbox: Any, config: Any) -> Any:
    """The server up (its thread started, the endpoint bound), or OpcuaConfigError with the
    reason (an endpoint that cannot be bound, a pki that cannot be written)."""
    from cellctl.runtime.faces.opcua_server import OpcuaError, PlantServer

    server = PlantServer(cell, board, inbox, config)
    try:
        server.start()
    except OpcuaError as e:
        raise OpcuaConfigError(str(e)) from e
    print(f"OPC UA: {config.endpoint}"
          + (" (anonymous observer)" if config.users.anonymous else ""), file=sys.stderr)
    return server


class PlantFace:
    """`sim --opcua PORT`: the snapshot board and the server over the simulated shift (the
    server up, or OpcuaConfigError with the reason)."""

    def __init__(self, cell: Cell, port: int) -> None:
        from cellctl.runtime.faces.cell_snapshot import SnapshotBoard
        from cellctl.runtime.ports.plant import PlantInbox

        self.board, self.inbox = SnapshotBoard(), PlantInbox()
        self.server = start_server(cell, self.board, self.inbox, sim_config(cell, port))

    def attach(self, runner: Any) -> None:
        """The runner takes the plant's calls and publishes its snapshots to the board."""
        from cellctl.runtime.faces.publish import SnapshotPublisher
        from cellctl.runtime.ports.plant import PlantDesk

        runner.inbox, runner.desk = self.inbox, PlantDesk(runner)
        SnapshotPublisher(runner, self.board)

    def close(self) -> None:
        self.server.stop()
