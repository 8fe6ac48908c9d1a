"""Downtime after a restart on the right clock (DESIGN §8, §12).

The journal keeps, beside each record's wall time, `CLOCK_BOOTTIME` (which counts suspend and
never steps) and, with each start, the boot id. A restart on the same boot measures the time
the controller was down on the boot clock, so an NTP step between crash and restart does not
enter the job's measured duration; after a reboot only the wall clock spans the gap, so it is
used, capped, and both are marked in the report.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

BOOT_ID = Path("/proc/sys/kernel/random/boot_id")
WALL_CAP_S = 3600.0  # a wall-clock gap counted at most this long (a reboot, a clock step)


def boot_id() -> str | None:
    try:
        return BOOT_ID.read_text().strip()
    except OSError:
        return None


def boot_time() -> float:
    """Seconds on CLOCK_BOOTTIME (monotonic, suspend included; falls back to monotonic)."""
    clock = getattr(time, "CLOCK_BOOTTIME", time.CLOCK_MONOTONIC)
    return time.clock_gettime(clock)


@dataclass(frozen=True)
class Downtime:
    seconds: float
    clock: str  # boot | wall
    capped: bool


def downtime(resume: Any, now_wall: float | None = None, now_boot: float | None = None,
             this_boot: str | None = None) -> Downtime:
    """How long the controller was down since the journal's last record."""
    this_boot = boot_id() if this_boot is None else this_boot
    if (this_boot is not None and resume.boot_id == this_boot
            and resume.last_boot is not None):
        now = boot_time() if now_boot is None else now_boot
        return Downtime(max(0.0, now - resume.last_boot), "boot", False)
    now = time.time() if now_wall is None else now_wall
    gap = now - resume.last_wall
    capped = not 0.0 <= gap <= WALL_CAP_S
    return Downtime(min(max(0.0, gap), WALL_CAP_S), "wall", capped)
