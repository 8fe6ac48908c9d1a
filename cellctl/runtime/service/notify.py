"""sd_notify for `cellctl run` under systemd (`Type=notify`), and the scan loop's watchdog.

The protocol is one datagram per message to the AF_UNIX socket named by `$NOTIFY_SOCKET`
(sd_notify(3); a leading '@' names the Linux abstract namespace), newline-separated
`KEY=VALUE` lines. It is small enough that a dependency would cost more than it saves: the
pure-Python packages on PyPI (sdnotify, sd-notify) are unmaintained since 2017/2020 and
systemd-python needs libsystemd headers to build. The kernel attaches the sender's
credentials for systemd (SO_PASSCRED on its side), so nothing else is needed.

The controller must never stop for its supervisor: every send is non-blocking, a failure is
logged once (until a send succeeds again) and never raised, and without `$NOTIFY_SOCKET` (a
shell start, a test) every call is a no-op.

The watchdog runs on the real monotonic clock, not on the cell clock: systemd measures
`WatchdogSec=` in wall seconds whatever `--speed` the cell runs at.
"""

from __future__ import annotations

import os
import socket
import time
from collections.abc import Callable, Mapping

from cellctl.logs import get_logger

log = get_logger(__name__)


def _address(value: str) -> str:
    """The socket address sd_notify(3) means: '@name' is '\\0name' in the abstract namespace."""
    return "\0" + value[1:] if value.startswith("@") else value


def _watchdog_interval(environ: Mapping[str, str], pid: int) -> float | None:
    """`$WATCHDOG_USEC` in seconds when it is meant for this process (sd_watchdog_enabled(3):
    `$WATCHDOG_PID` unset or ours), else None; a malformed value is logged and ignored."""
    usec = environ.get("WATCHDOG_USEC")
    if not usec:
        return None
    owner = environ.get("WATCHDOG_PID")
    try:
        if owner and int(owner) != pid:
            return None
        value = int(usec)
    except ValueError:
        log.warning("notify.watchdog_env_invalid", WATCHDOG_USEC=usec, WATCHDOG_PID=owner)
        return None
    return value / 1e6 if value > 0 else None


class Notifier:
    """Tells systemd the service's state: READY, STATUS, WATCHDOG pings, STOPPING.

    `environ`, `clock` and `pid` are injectable for tests; by default the process's
    environment, `time.monotonic` and `os.getpid()`.
    """

    def __init__(self, environ: Mapping[str, str] | None = None,
                 clock: Callable[[], float] = time.monotonic, pid: int | None = None) -> None:
        env = os.environ if environ is None else environ
        self._target = env.get("NOTIFY_SOCKET") or None
        self._interval = (_watchdog_interval(env, os.getpid() if pid is None else pid)
                          if self._target else None)
        self._clock = clock
        self._sock: socket.socket | None = None
        self._status: str | None = None
        self._last_ping: float | None = None
        self._failing = False  # a send failed and was logged; log again only after a success

    @property
    def enabled(self) -> bool:
        """True when systemd listens (`$NOTIFY_SOCKET` set)."""
        return self._target is not None

    @property
    def watchdog_interval_s(self) -> float | None:
        """`WatchdogSec=` in seconds when systemd expects pings from this process, else None."""
        return self._interval

    # messages ---------------------------------------------------------------------------
    def notify(self, *lines: str) -> bool:
        """Send `KEY=VALUE` lines as one datagram; True when it went out (False when disabled
        or the send failed, which is logged once)."""
        if self._target is None or not lines:
            return False
        payload = "\n".join(lines).encode("utf-8", "replace")
        try:
            if self._sock is None:
                self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
                self._sock.setblocking(False)  # a full queue drops a message, never a scan
            self._sock.sendto(payload, _address(self._target))
        except OSError as e:
            if not self._failing:
                log.warning("notify.send_failed", socket=self._target, error=str(e),
                            message=lines[0])
            self._failing = True
            return False
        if self._failing:
            log.info("notify.send_recovered", socket=self._target)
        self._failing = False
        return True

    def ready(self, status: str | None = None) -> bool:
        """READY=1: the buses are up and the journal is open (start-up is complete)."""
        return self._state("READY=1", status)

    def status(self, text: str) -> bool:
        """STATUS=text, shown by `systemctl status`; sent only when the text changes."""
        if not self._remember(text):
            return False
        return self.notify(f"STATUS={self._status}")

    def stopping(self, status: str | None = None) -> bool:
        """STOPPING=1: SIGTERM taken, the robot is being brought to its safe state."""
        return self._state("STOPPING=1", status)

    def _state(self, line: str, status: str | None) -> bool:
        """A state line, with STATUS= when `status` is new (one datagram: systemd sees both)."""
        lines = [line]
        if status is not None and self._remember(status):
            lines.append(f"STATUS={self._status}")
        return self.notify(*lines)

    def extend_timeout(self, seconds: float) -> bool:
        """EXTEND_TIMEOUT_USEC: ask for `seconds` more before the start or stop timeout
        (systemd >= 236), e.g. while on_stop="finish" waits for a long robot task."""
        return self.notify(f"EXTEND_TIMEOUT_USEC={max(0, int(seconds * 1e6))}")

    # watchdog ---------------------------------------------------------------------------
    def watchdog_due(self, now: float | None = None) -> bool:
        """True when a WATCHDOG=1 is expected and half the interval has passed since the last
        one (sd_watchdog_enabled(3) recommends pinging at half the interval)."""
        if self._interval is None:
            return False
        if self._last_ping is None:
            return True
        t = self._clock() if now is None else now
        return t - self._last_ping >= self._interval / 2

    def watchdog(self, now: float | None = None) -> bool:
        """WATCHDOG=1 when due (rate-limited to half the interval); True when one went out."""
        if not self.watchdog_due(now):
            return False
        t = self._clock() if now is None else now
        sent = self.notify("WATCHDOG=1")
        if sent:
            self._last_ping = t
        return sent

    def close(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None

    def _remember(self, text: str) -> bool:
        """Keep `text` (one line: systemd shows STATUS= as one line) as the status; False when
        it is the status already sent."""
        line = " ".join(text.splitlines())
        if line == self._status:
            return False
        self._status = line
        return True


class Watchdog:
    """The scan loop's side of `WatchdogSec=`: pings only while scans keep their deadlines.

    The scan runner calls `kick(healthy)` once per scan, `healthy` meaning this scan began
    within its period (no overrun). A ping goes out when none of the last `on_time` scans was
    late and the notifier says one is due, so scans that keep overrunning, or a scan that
    never returns, stop the pings and systemd restarts the service after `WatchdogSec=`.
    Safe next to other threads' `status()`/`stopping()`: each message is one datagram.
    """

    def __init__(self, notifier: Notifier, on_time: int = 3) -> None:
        if on_time < 1:
            raise ValueError(f"on_time must be >= 1 scan, got {on_time}")
        self.notifier = notifier
        self.on_time = on_time
        self._streak = on_time  # consecutive healthy scans, up to on_time (none late yet)
        self._withholding = False
        self.withheld = 0  # scans at which a ping was due but withheld because scans were late

    @property
    def healthy(self) -> bool:
        """None of the last `on_time` scans was late."""
        return self._streak >= self.on_time

    def kick(self, healthy: bool, now: float | None = None) -> bool:
        """One scan's health; True when a WATCHDOG=1 went out. `now` is real monotonic
        seconds (default the notifier's clock), never cell time."""
        self._streak = min(self._streak + 1, self.on_time) if healthy else 0
        if not self.notifier.watchdog_due(now):
            return False
        if not self.healthy:
            self.withheld += 1
            if not self._withholding:
                log.warning("notify.watchdog_withheld", reason="scans missed their deadlines")
            self._withholding = True
            return False
        sent = self.notifier.watchdog(now)
        if sent and self._withholding:
            log.info("notify.watchdog_resumed", withheld=self.withheld)
            self._withholding = False
        return sent
