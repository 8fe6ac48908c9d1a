"""The connection handlers of the simulated servers (CAN hub, Dashboard): tracked while they
run, so that a server's stop() ends them cleanly: let the closed ones finish, cancel the rest."""

from __future__ import annotations

import asyncio


def track(tasks: set[asyncio.Task[None]]) -> None:
    """Remember the running connection handler, so that stop() can end it cleanly."""
    task = asyncio.current_task()
    if task is not None:
        tasks.add(task)  # type: ignore[arg-type]
        task.add_done_callback(tasks.discard)  # type: ignore[arg-type]


async def cancel(tasks: set[asyncio.Task[None]], grace_s: float = 1.0) -> None:
    """Let handlers whose connection was closed end by themselves; cancel what is left."""
    current = asyncio.current_task()
    pending = [t for t in tasks if t is not current and not t.done()]
    if pending:
        _, late = await asyncio.wait(pending, timeout=grace_s)
        for t in late:
            t.cancel()
