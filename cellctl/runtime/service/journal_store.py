"""The journal file's housekeeping: its schema made in one transaction, the integrity and
free-space checks at open, and retention (old shifts moved to an archive beside it).

Kept apart from `journal.py` (the writer's face) because none of it runs during a scan: these
run when a journal is opened or a shift begins.
"""

from __future__ import annotations

import os
import sqlite3
from pathlib import Path
from typing import Any

SCHEMA_SQL = (
    "CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL)",
    """CREATE TABLE IF NOT EXISTS records (
        id INTEGER PRIMARY KEY AUTOINCREMENT,
        shift INTEGER NOT NULL,
        wall REAL NOT NULL,
        kind TEXT NOT NULL,
        data TEXT NOT NULL
    )""",
    "CREATE INDEX IF NOT EXISTS records_shift ON records (shift, id)",
)


class StoreError(Exception):
    """The file cannot be used as a journal (the message says why)."""


def create_schema(con: sqlite3.Connection, meta: Any, schema: str = "main") -> None:
    """The tables and the meta rows, one transaction (BEGIN .. COMMIT)."""
    con.execute("BEGIN IMMEDIATE")
    try:
        for sql in SCHEMA_SQL:
            con.execute(sql.replace("IF NOT EXISTS ", f"IF NOT EXISTS {schema}.", 1))
        con.executemany(f"INSERT INTO {schema}.meta VALUES (?, ?)", [
            ("schema", str(meta.schema)), ("cell_name", meta.cell_name),
            ("cell_digest", meta.cell_digest), ("created", repr(meta.created))])
        con.execute("COMMIT")
    except BaseException:
        con.execute("ROLLBACK")
        raise


def integrity(con: sqlite3.Connection, path: Path) -> None:
    """`PRAGMA quick_check`: a damaged page is refused with what SQLite found (DESIGN §8)."""
    from cellctl.runtime.service.journal import JournalError

    try:
        rows = [r[0] for r in con.execute("PRAGMA quick_check(5)")]
    except sqlite3.DatabaseError as e:
        raise JournalError(f"{path}: damaged journal (integrity check: {e})") from e
    if rows != ["ok"]:
        raise JournalError(f"{path}: damaged journal (integrity check: {'; '.join(rows)}); "
                           "move it away and start a new one — `cellctl report` names what "
                           "it can still read")


def free_space(path: Path, min_free_mb: float) -> None:
    """Refuse to start below `min_free_mb` free where the journal lives."""
    from cellctl.runtime.service.journal import JournalError

    where = path.parent
    while not where.exists() and where != where.parent:
        where = where.parent
    try:
        st = os.statvfs(where)
    except OSError as e:
        raise JournalError(f"{path}: cannot check free space: {e.strerror or e}") from e
    free_mb = st.f_bavail * st.f_frsize / 2**20
    if free_mb < min_free_mb:
        raise JournalError(f"{path}: only {free_mb:.1f} MB free on {where} ([journal] "
                           f"min_free_mb = {min_free_mb:g}); free some space first")


def archive_path(path: Path, first: int, last: int) -> Path:
    """`<journal stem>-<first shift>-<last shift>.sqlite` beside the journal (DESIGN §12)."""
    return path.with_name(f"{path.stem}-{first}-{last}.sqlite")


def archive_old_shifts(con: sqlite3.Connection, path: Path, meta: Any, current: int,
                       keep: int) -> Path | None:
    """Move the shifts before the newest `keep` (counting `current`) to an archive; copied
    first and deleted after (a crash in between copies again, ids kept: no record twice)."""
    cut = current - keep  # shifts <= cut go
    row = con.execute("SELECT MIN(shift), MAX(shift) FROM records WHERE shift <= ?",
                      (cut,)).fetchone()
    if row[0] is None:
        return None
    first, last = int(row[0]), int(row[1])
    dest = archive_path(path, first, last)
    con.execute("ATTACH DATABASE ? AS arch", (f"file:{dest}?mode=rwc",))
    try:
        has = con.execute("SELECT COUNT(*) FROM arch.sqlite_master WHERE name='meta'"
                          ).fetchone()[0]
        if not has:
            create_schema(con, meta, "arch")
        con.execute("BEGIN IMMEDIATE")
        con.execute("INSERT OR IGNORE INTO arch.records SELECT * FROM main.records "
                    "WHERE shift BETWEEN ? AND ?", (first, last))
        con.execute("COMMIT")
        con.execute("BEGIN IMMEDIATE")
        con.execute("DELETE FROM main.records WHERE shift BETWEEN ? AND ?", (first, last))
        con.execute("COMMIT")
    except BaseException:
        if con.in_transaction:
            con.execute("ROLLBACK")
        raise
    finally:
        con.execute("DETACH DATABASE arch")
    return dest
