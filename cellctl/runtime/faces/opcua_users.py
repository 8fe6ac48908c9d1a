"""Who may do what on the OPC UA server: the users file, its password hashes, the two roles.

The users file (DESIGN §6) is TOML, `[users.NAME] role = "observer" | "operator"` and
`password = "pbkdf2_sha256$ITER$SALT$HASH"` (salt and hash base64), written by `cellctl
opcua-user` and readable only by the service user (0600). An observer browses, reads and
subscribes; an operator may also call the methods. Anonymous, where the cell file allows it,
is an observer. The roles are enforced per request through asyncua's documented extension
points (a `UserManager` for the log-in, a `PermissionRuleset` for each request), and the
caller's name travels with the request (a context variable) to the method that runs it.
"""

from __future__ import annotations

import base64
import contextvars
import hashlib
import hmac
import os
import secrets
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from asyncua import ua
from asyncua.crypto.permission_rules import USER_TYPES, PermissionRuleset, User, UserRole
from asyncua.server.user_managers import UserManager

from cellctl import logs

ROLES = ("observer", "operator")
ITERATIONS = 200_000
ANONYMOUS = "anonymous"
_log = logs.get_logger("cellctl.runtime.opcua")
# the user of the request being served (set for each request, read by the methods)
caller: contextvars.ContextVar[str] = contextvars.ContextVar("opcua_caller", default="")


class UsersFileError(Exception):
    """The users file cannot be used; the message names the file and the entry."""


@dataclass(frozen=True)
class Account:
    name: str
    role: str
    password: str  # the pbkdf2_sha256 hash


def hash_password(password: str, iterations: int = ITERATIONS) -> str:
    salt = secrets.token_bytes(16)
    digest = hashlib.pbkdf2_hmac("sha256", password.encode(), salt, iterations)
    return (f"pbkdf2_sha256${iterations}${base64.b64encode(salt).decode()}$"
            f"{base64.b64encode(digest).decode()}")


def check_password(password: str, stored: str) -> bool:
    """True when `password` matches the stored hash (constant-time compare)."""
    try:
        algo, iters, salt, digest = stored.split("$")
        if algo != "pbkdf2_sha256":
            return False
        got = hashlib.pbkdf2_hmac("sha256", password.encode(), base64.b64decode(salt),
                                  int(iters))
        return hmac.compare_digest(got, base64.b64decode(digest))
    except (ValueError, TypeError):
        return False


def load_users(path: str | Path) -> dict[str, Account]:
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except OSError as e:
        raise UsersFileError(f"{p}: cannot read: {e.strerror or e}") from None
    except tomllib.TOMLDecodeError as e:
        raise UsersFileError(f"{p}: not valid TOML: {e}") from None
    users = data.get("users", {})
    if not isinstance(users, dict):
        raise UsersFileError(f"{p}: users: must be a table")
    out = {}
    for name, entry in users.items():
        if not isinstance(entry, dict):
            raise UsersFileError(f"{p}: users.{name}: must be a table")
        role, pw = entry.get("role"), entry.get("password")
        if role not in ROLES:
            raise UsersFileError(f"{p}: users.{name}.role: must be one of {', '.join(ROLES)}, "
                                 f"got {role!r}")
        if not isinstance(pw, str) or not pw.startswith("pbkdf2_sha256$") or pw.count("$") != 3:
            raise UsersFileError(f"{p}: users.{name}.password: must be "
                                 "pbkdf2_sha256$ITER$SALT$HASH (cellctl opcua-user writes it)")
        out[name] = Account(name, role, pw)
    return out


def save_user(path: str | Path, name: str, role: str, password: str) -> None:
    """Add or replace one user; the file is (re)written 0600, atomically."""
    p = Path(path)
    users = load_users(p) if p.exists() else {}
    users[name] = Account(name, role, hash_password(password))
    lines = ["# cellctl OPC UA users (cellctl opcua-user); keep this file 0600", ""]
    for a in users.values():
        lines += [f'[users."{a.name}"]', f'role = "{a.role}"', f'password = "{a.password}"', ""]
    tmp = p.with_name(p.name + ".tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w", encoding="utf-8") as f:
        f.write("\n".join(lines))
    os.chmod(tmp, 0o600)
    os.replace(tmp, p)


class CellUsers(UserManager):
    """asyncua's log-in hook: a user name and password from the users file, or anonymous
    where allowed; None refuses the session (BadUserAccessDenied / BadIdentityTokenRejected)."""

    def __init__(self, accounts: dict[str, Account], anonymous: bool) -> None:
        self.accounts, self.anonymous = accounts, anonymous
        self.roles: dict[str, str] = {ANONYMOUS: "observer"}

    def get_user(self, iserver: Any, username: str | None = None, password: str | None = None,
                 certificate: Any = None) -> User | None:
        if username is None:
            if self.anonymous:
                return User(role=UserRole.Anonymous, name=ANONYMOUS)
            _log.warning("opcua log-in refused: anonymous is off", job=None, level=None,
                         task=None, agent=None)
            return None
        acc = self.accounts.get(username)
        if acc is None or not check_password(password or "", acc.password):
            _log.warning("opcua log-in refused: wrong user name or password", user=username,
                         job=None, level=None, task=None, agent=None)
            return None
        self.roles[acc.name] = acc.role
        return User(role=UserRole.User, name=acc.name)


_READ_ONLY = {ua.NodeId(i) for i in USER_TYPES} - {
    ua.NodeId(ua.ObjectIds.CallRequest_Encoding_DefaultBinary),
    ua.NodeId(ua.ObjectIds.WriteRequest_Encoding_DefaultBinary)}
_OPERATOR = _READ_ONLY | {ua.NodeId(ua.ObjectIds.CallRequest_Encoding_DefaultBinary)}


class CellRoles(PermissionRuleset):
    """Each request against the caller's role: observers (and anonymous) browse, read and
    subscribe; operators call the methods too; nobody writes or changes the address space."""

    def __init__(self, users: CellUsers) -> None:
        self.users = users

    def check_validity(self, user: Any, action_type_id: Any, body: Any) -> bool:
        name = getattr(user, "name", None) or ANONYMOUS
        role = self.users.roles.get(name, "observer") if user.role != UserRole.Anonymous \
            else "observer"
        caller.set(name)
        allowed = action_type_id in (_OPERATOR if role == "operator" else _READ_ONLY)
        if not allowed:
            _log.warning("opcua request refused for the role", user=name, role=role,
                         request=str(action_type_id), job=None, level=None, task=None,
                         agent=None)
        return allowed
