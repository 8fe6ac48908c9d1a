"""The journal's writer thread: the scan never waits on fsync (DESIGN §8).

The scan hands each scan's records and the release of its output image to `submit`; this
thread commits them (`synchronous=FULL`) and only then releases the output, in scan order —
so "committed before it goes out" still holds while a slow disk delays only this thread. A
scan without records whose predecessors are all out is released at once, on the scan thread.
A commit that fails (disk full, I/O error) is retried every `retry_s`; meanwhile `fault()`
says why, and so does a commit slower than the bound: the controller holds the cell on it.
"""

from __future__ import annotations

import contextlib
import os
import threading
import time
from collections import deque
from collections.abc import Callable
from typing import Any

from cellctl import logs

Release = Callable[[], None]
_log = logs.get_logger("cellctl.runtime.service.journal_writer")
# test-only: a slow disk, this many ms before each commit (the soak's slow-disk figure)
DELAY_ENV = "CELLCTL_TEST_JOURNAL_DELAY_MS"


class JournalWriter:
    """Commits the scans' records off the scan thread, then releases their outputs."""

    def __init__(self, journal: Any, retry_s: float = 1.0,
                 delay_s: float | None = None) -> None:
        self.journal = journal
        self.retry_s = retry_s
        env = os.environ.get(DELAY_ENV)
        self.delay_s = delay_s if delay_s is not None else (float(env) / 1000 if env else 0.0)
        self._queue: deque[tuple[list[dict[str, Any]], Release | None]] = deque()
        self._cv = threading.Condition()
        self._busy = False  # a batch is being committed or released
        self._since: float | None = None  # monotonic start of the commit under way
        self._stop = False
        self.error: str | None = None  # the last commit's failure; None once one succeeds
        self.commits = 0
        self.failures = 0
        self._thread = threading.Thread(target=self._run, name="cellctl-journal", daemon=True)
        self._thread.start()

    def submit(self, records: list[dict[str, Any]], release: Release | None) -> None:
        """One scan's records and its output's release (called on the scan thread)."""
        with self._cv:
            direct = not records and not self._queue and not self._busy
            if not direct:
                self._queue.append((records, release))
                self._cv.notify()
        if direct and release is not None:
            release()

    def fault(self, timeout_s: float) -> str | None:
        """Why the journal holds the cell now: a failed commit, or one slower than
        `timeout_s` ([journal] commit_timeout_ms); None when it keeps up."""
        if self.error is not None:
            return f"journal cannot be written: {self.error}"
        since = self._since
        if since is not None and time.monotonic() - since > timeout_s:
            return (f"journal cannot be written: a commit has taken "
                    f"{time.monotonic() - since:.1f} s (bound {timeout_s:g} s)")
        return None

    @property
    def pending(self) -> int:
        with self._cv:
            return len(self._queue) + self._busy

    def drain(self, timeout_s: float = 5.0) -> bool:
        """Wait until all that was submitted is committed and released (a new journal shift
        begins on the scan thread); True when it was."""
        deadline = time.monotonic() + timeout_s
        with self._cv:
            while (self._queue or self._busy) and time.monotonic() < deadline:
                self._cv.wait(0.01)
            return not self._queue and not self._busy

    def close(self, timeout_s: float = 3.0) -> bool:
        """Commit what is queued if the disk lets us within `timeout_s`; never raises.
        True when everything was committed."""
        with self._cv:
            self._stop = True
            self._cv.notify()
        self._thread.join(timeout_s)
        return not self._thread.is_alive() and self.error is None

    # the writer thread ------------------------------------------------------------------
    def _run(self) -> None:
        while True:
            with self._cv:
                while not self._queue and not self._stop:
                    self._cv.wait()
                if not self._queue:
                    return
                batch = list(self._queue)
                self._queue.clear()
                self._busy = True
                self._since = time.monotonic()
            try:
                for records, _ in batch:
                    for rec in records:
                        self.journal.add(rec)
                if not self._commit():
                    return  # stopped while the disk refused: the outputs stay held
                for _, release in batch:
                    if release is not None:
                        try:
                            release()
                        except Exception:  # noqa: BLE001 - an I/O hand-over never ends this thread
                            _log.exception("releasing a scan's output failed")
            finally:
                with self._cv:
                    self._busy = False
                    self._since = None

    def _commit(self) -> bool:
        """Commit the buffered records, retrying every `retry_s` until it succeeds (or the
        writer is stopped and one more try fails)."""
        while True:
            if self.delay_s:
                time.sleep(self.delay_s)
            try:
                self.journal.commit()
                self.commits += 1
                if self.error is not None:
                    _log.warning("journal written again", previous=self.error)
                self.error = None
                return True
            except Exception as e:  # noqa: BLE001 - disk full, I/O error: a state, not a crash
                self.failures += 1
                why = f"{type(e).__name__}: {e}"
                if why != self.error:
                    _log.error("journal cannot be written", reason=why)
                self.error = why
            with self._cv:
                if self._stop:
                    return False
                self._cv.wait(self.retry_s)
                if self._stop:
                    with contextlib.suppress(Exception):
                        self.journal.commit()
                        self.error = None
                        return True
                    return False
