"""A command written the moment the scan hands it over, between the poller's reads.

The robot poller reads the registers on a fixed 20 ms tick (the script polls no faster); a
command the scan submits in between is written at once on the state that tick read, instead
of waiting for the next one (DESIGN §9: panel button → robot command written within one scan).
That is the handshake's own order — a poll, then 129–131, then CMD_SEQ alone — with time
between the poll and the writes, which the exhaustive model already interleaves with every
script step: `may_send` and `choose_seq` decide on the last poll exactly as in `scan()`, and a
stop or fault that comes in between is seen at the next tick, which withdraws an untaken
command as it does for a fault that comes just after a write.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from drivers.robot import LinkError

if TYPE_CHECKING:
    from drivers.robot import RobotDriver


async def write_now(d: RobotDriver) -> bool:
    """Write the queued command now if the last poll allows it; True when it was written.
    Nothing is read; a link error is handled as in `scan()` (the link is dropped, the
    command's unsure write decided after the reconnect)."""
    cmd = d.queued
    if cmd is None or not d.connected:
        return False
    now = d.clock()
    try:
        await d._send(now)
    except (LinkError, OSError) as e:
        await d._lost(now, f"link error: {e}")
        return False
    return cmd.written
