"""`cellctl opcua-user` and the users file (DESIGN §6): the password from stdin, the hash
`pbkdf2_sha256$ITER$SALT$HASH` (base64), the file 0600; `[opcua]` checked before `run` starts
anything (no users file without anonymous, a users file others may read: exit 2)."""

from __future__ import annotations

import base64
import hashlib
import stat
import tomllib
from pathlib import Path

from click.testing import CliRunner

from cellctl.cli import cli
from cellctl.core.cellfile import load_cell
from cellctl.runtime.faces.opcua_users import CellUsers, check_password, load_users

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "paper_cell.toml"


def test_opcua_user_writes_a_pbkdf2_hash_in_a_0600_file(tmp_path: Path) -> None:
    users = tmp_path / "users.toml"
    r = CliRunner().invoke(cli, ["opcua-user", str(users), "mes", "--role", "operator"],
                           input="pa$$ word\n")
    assert r.exit_code == 0, r.output
    r = CliRunner().invoke(cli, ["opcua-user", str(users), "scada", "--role", "observer"],
                           input="other\n")
    assert r.exit_code == 0, r.output
    assert stat.S_IMODE(users.stat().st_mode) == 0o600
    entry = tomllib.loads(users.read_text())["users"]["mes"]
    assert entry["role"] == "operator"
    algo, iters, salt, digest = entry["password"].split("$")
    # recomputed here with hashlib, by the format's own definition
    want = hashlib.pbkdf2_hmac("sha256", b"pa$$ word", base64.b64decode(salt), int(iters))
    assert algo == "pbkdf2_sha256" and base64.b64decode(digest) == want
    acc = load_users(users)
    assert {a.role for a in acc.values()} == {"operator", "observer"}
    assert check_password("pa$$ word", acc["mes"].password)
    assert not check_password("pa$$ word ", acc["mes"].password)
    m = CellUsers(acc, anonymous=False)
    assert m.get_user(None, "mes", "pa$$ word").name == "mes"
    assert m.get_user(None, "mes", "wrong") is None
    assert m.get_user(None, "nobody", "x") is None
    assert m.get_user(None) is None  # anonymous is off
    assert CellUsers(acc, anonymous=True).get_user(None).name == "anonymous"
    # replacing a user keeps the others
    r = CliRunner().invoke(cli, ["opcua-user", str(users), "mes", "--role", "observer"],
                           input="new\n")
    acc = load_users(users)
    assert acc["mes"].role == "observer" and check_password("new", acc["mes"].password)
    assert "scada" in acc
    r = CliRunner().invoke(cli, ["opcua-user", str(users), "x", "--role", "admin"], input="p\n")
    assert r.exit_code == 2


def _cell(tmp: Path, opcua: str) -> Path:
    text = EXAMPLE.read_text().split("\n[robot]")[0]
    p = tmp / "cell.toml"
    p.write_text(text + f"""
[robot]
host = "127.0.0.1"
[panel]
interface = "virtual"
channel = "x"
[journal]
path = "{tmp / 'journal.sqlite'}"
[opcua]
{opcua}
""")
    return p


def test_run_refuses_a_bad_opcua_section_before_anything(tmp_path: Path) -> None:
    cell = _cell(tmp_path, 'endpoint = "opc.tcp://127.0.0.1:4999"')
    r = CliRunner().invoke(cli, ["run", str(cell)])
    assert r.exit_code == 2 and "users_file" in r.output
    assert not (tmp_path / "journal.sqlite").exists()  # nothing opened
    users = tmp_path / "users.toml"
    users.write_text("[users]\n")
    users.chmod(0o644)
    cell = _cell(tmp_path, f'users_file = "{users}"')
    r = CliRunner().invoke(cli, ["run", str(cell)])
    assert r.exit_code == 2 and "chmod 600" in r.output
    r = CliRunner().invoke(cli, ["validate", str(_cell(tmp_path, 'endpoint = "http://x"'))])
    assert r.exit_code == 2 and "opcua.endpoint" in r.output
    r = CliRunner().invoke(cli, ["validate", str(_cell(tmp_path, "anonymous = 1"))])
    assert r.exit_code == 2 and "opcua.anonymous" in r.output


def test_an_empty_shift_is_allowed_with_opcua_only(tmp_path: Path) -> None:
    cell = _cell(tmp_path, "anonymous = true")
    cell.write_text(cell.read_text().replace('jobs = ["J1", "J2"]', "jobs = []"))
    assert load_cell(cell).shift == ()
    plain = tmp_path / "plain.toml"
    plain.write_text(cell.read_text().split("\n[opcua]")[0])
    r = CliRunner().invoke(cli, ["validate", str(plain)])
    assert r.exit_code == 2 and "shift.jobs" in r.output
