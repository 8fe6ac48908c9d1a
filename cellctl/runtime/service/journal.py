"""The journal (DESIGN §8): SQLite in WAL mode, one row per record, committed before its output.

Every record of the shift (the records of `record.py`, the execution snapshots, the robot
commands and what the robot said of them, pauses, faults and recoveries) is a JSON row. A scan's
records are committed in one transaction with `synchronous=FULL` *before* the scan's output image
goes to the wires, so after a crash or a power loss the journal knows at least everything the
cell was told. The file belongs to one cell: its name and a digest of what the plans depend on
(tasks, jobs, shift, metrics) are kept in `meta`; a journal of another cell, of a newer schema,
one that is not a journal, or one another process holds is refused with the reason and never
written. One `cellctl run` at a time holds an exclusive `flock` on the file; readers
(`cellctl report`) open it read-only and may read it while a service writes it.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import sqlite3
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cellctl.core.digest import cell_digest
from cellctl.core.model import Cell
from cellctl.runtime.service.downtime import boot_time
from cellctl.runtime.service.journal_store import (
    archive_old_shifts,
    create_schema,
    integrity,
)
from cellctl.runtime.service.journal_store import free_space as _free_space

SCHEMA = 1
MIN_FREE_MB = 100.0  # [journal] min_free_mb
KEEP_SHIFTS = 100  # [journal] keep_shifts
Record = dict[str, Any]


class JournalError(Exception):
    """The journal cannot be used; the message says why (exit 2, nothing written)."""


@dataclass(frozen=True)
class Meta:
    schema: int
    cell_name: str
    cell_digest: str
    created: float


def _connect(path: Path, readonly: bool) -> sqlite3.Connection:
    uri = f"file:{path}?mode=ro" if readonly else f"file:{path}?mode=rwc"
    con = sqlite3.connect(uri, uri=True, timeout=2.0, isolation_level=None,
                          check_same_thread=False)
    con.row_factory = sqlite3.Row
    return con


def _meta(con: sqlite3.Connection, path: Path) -> Meta | None:
    try:
        tables = {r[0] for r in con.execute("SELECT name FROM sqlite_master WHERE type='table'")}
    except sqlite3.DatabaseError as e:
        raise JournalError(f"{path}: not a cellctl journal ({e})") from e
    if not tables:
        return None
    if "meta" not in tables or "records" not in tables:
        raise JournalError(f"{path}: not a cellctl journal (tables {sorted(tables)})")
    rows = dict(con.execute("SELECT key, value FROM meta").fetchall())
    try:
        return Meta(int(rows["schema"]), rows["cell_name"], rows["cell_digest"],
                    float(rows["created"]))
    except (KeyError, ValueError) as e:
        raise JournalError(f"{path}: not a cellctl journal (meta incomplete: {e})") from e


class Journal:
    """The writer of one cell's journal (one process at a time)."""

    def __init__(self, path: Path, con: sqlite3.Connection, lock: int, meta: Meta,
                 keep_shifts: int = KEEP_SHIFTS) -> None:
        self.path, self.con, self._lock, self.meta = path, con, lock, meta
        self.keep_shifts = keep_shifts
        self._pending: list[tuple[float, Record]] = []
        row = con.execute("SELECT MAX(shift) FROM records").fetchone()
        self.shift = int(row[0] or 0)

    @classmethod
    def open(cls, path: str | Path, cell: Cell) -> Journal:
        """Open (or create) the journal of `cell`; JournalError with the reason otherwise
        (another cell, a newer schema, a damaged file, too little free space)."""
        path = Path(path)
        conf = cell.journal or {}
        _free_space(path, float(conf.get("min_free_mb", MIN_FREE_MB)))
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            lock = os.open(path, os.O_RDWR | os.O_CREAT, 0o640)
        except OSError as e:
            raise JournalError(f"{path}: cannot open: {e.strerror or e}") from e
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as e:
            os.close(lock)
            raise JournalError(f"{path}: locked by another process (is cellctl run already "
                               "running on this journal?)") from e
        try:
            con = _connect(path, readonly=False)
            meta = _meta(con, path)
            digest = cell_digest(cell)
            if meta is None:
                meta = cls._create(con, cell, digest)
            elif meta.schema > SCHEMA:
                raise JournalError(f"{path}: journal schema {meta.schema} is newer than this "
                                   f"cellctl's ({SCHEMA}); use a newer cellctl")
            elif (meta.cell_name, meta.cell_digest) != (cell.name, digest):
                raise JournalError(
                    f"{path}: journal of another cell ({meta.cell_name!r}, digest "
                    f"{meta.cell_digest}); this cell is {cell.name!r}, digest {digest}; "
                    "move the journal away or point [journal] path elsewhere")
            con.execute("PRAGMA journal_mode=WAL")
            con.execute("PRAGMA synchronous=FULL")
            integrity(con, path)
        except sqlite3.DatabaseError as e:
            with contextlib.suppress(Exception):
                con.close()
            os.close(lock)
            raise JournalError(f"{path}: not a cellctl journal ({e})") from e
        except JournalError:
            with contextlib.suppress(Exception):
                con.close()
            os.close(lock)
            raise
        return cls(path, con, lock, meta, int(conf.get("keep_shifts", KEEP_SHIFTS)))

    @staticmethod
    def _create(con: sqlite3.Connection, cell: Cell, digest: str) -> Meta:
        """Tables and meta in one transaction: a crash half-way leaves an empty file (made
        again at the next start), never one refused for ever as "meta incomplete"."""
        meta = Meta(SCHEMA, cell.name, digest, time.time())
        create_schema(con, meta)
        return meta

    # writing ---------------------------------------------------------------------------
    def new_shift(self) -> int:
        """The next shift's number; the shifts beyond `keep_shifts` go to an archive first."""
        self.shift += 1
        with contextlib.suppress(sqlite3.Error, OSError):  # retention never stops a shift
            archive_old_shifts(self.con, self.path, self.meta, self.shift, self.keep_shifts)
        return self.shift

    def add(self, rec: Record, wall: float | None = None) -> None:
        """Buffer a record; it is durable after the next `commit`."""
        rec.setdefault("boot", round(boot_time(), 3))  # the boot clock (downtime, §8)
        self._pending.append((time.time() if wall is None else wall, rec))

    def commit(self) -> int:
        """Write the buffered records in one transaction (synchronous=FULL); how many."""
        if not self._pending:
            return 0
        rows = [(self.shift, w, r["kind"], json.dumps(r, default=str))
                for w, r in self._pending]
        with self.con:
            self.con.execute("BEGIN IMMEDIATE")
            self.con.executemany(
                "INSERT INTO records (shift, wall, kind, data) VALUES (?, ?, ?, ?)", rows)
        n, self._pending = len(self._pending), []
        return n

    def records(self, shift: int | None = None) -> list[Record]:
        return _records(self.con, self.shift if shift is None else shift)

    def close(self) -> None:
        """Commit what is buffered if the disk lets us; never raises (shutdown goes on)."""
        with contextlib.suppress(Exception):
            self.commit()
        with contextlib.suppress(Exception):
            self.con.close()
        with contextlib.suppress(OSError):
            os.close(self._lock)


def _records(con: sqlite3.Connection, shift: int) -> list[Record]:
    out = []
    for row in con.execute("SELECT wall, data FROM records WHERE shift = ? ORDER BY id",
                           (shift,)):
        rec = json.loads(row["data"])
        rec["wall"] = row["wall"]
        rec["_shift"] = shift
        out.append(rec)
    return out


def read_journal(path: str | Path, shift: int | None = None, check: bool = False
                 ) -> tuple[Meta, list[Record]]:
    """Read-only: the journal's meta and one shift's records (the last by default);
    `check`: the integrity check first (`cellctl report`)."""
    path = Path(path)
    if not path.is_file():
        raise JournalError(f"{path}: no such journal")
    try:
        con = _connect(path, readonly=True)
    except sqlite3.Error as e:
        raise JournalError(f"{path}: cannot open: {e}") from e
    try:
        meta = _meta(con, path)
        if meta is None:
            raise JournalError(f"{path}: empty file, not a cellctl journal")
        if meta.schema > SCHEMA:
            raise JournalError(f"{path}: journal schema {meta.schema} is newer than this "
                               f"cellctl's ({SCHEMA})")
        if check:
            integrity(con, path)
        if shift is None:
            shift = int(con.execute("SELECT MAX(shift) FROM records").fetchone()[0] or 0)
        elif shift >= 1 and not con.execute("SELECT 1 FROM records WHERE shift = ? LIMIT 1",
                             (shift,)).fetchone():
            have = [r[0] for r in con.execute("SELECT DISTINCT shift FROM records "
                                              "ORDER BY shift")]
            span = f"{have[0]}..{have[-1]}" if have else "none"
            raise JournalError(f"{path}: no shift {shift} in this journal (shifts: {span})")
        return meta, _records(con, shift)
    except sqlite3.DatabaseError as e:
        raise JournalError(f"{path}: not a cellctl journal ({e})") from e
    finally:
        con.close()


def journal_shifts(path: str | Path) -> list[int]:
    """Read-only: the numbers of the shifts a journal (or an archive of one) holds."""
    path = Path(path)
    read_journal(path, 0)  # the same checks (no such file, not a journal, newer schema)
    con = _connect(path, readonly=True)
    try:
        return [int(r[0]) for r in con.execute("SELECT DISTINCT shift FROM records "
                                               "ORDER BY shift")]
    except sqlite3.DatabaseError as e:
        raise JournalError(f"{path}: not a cellctl journal ({e})") from e
    finally:
        con.close()
