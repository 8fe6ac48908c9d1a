"""A touch on the operator screen, as the panel port takes it (DESIGN §8, §12 "Operator
screen"): it enters the scan as a panel press does, and its answer goes back to the page's
waiting request on the screen server's event loop."""

from __future__ import annotations

import asyncio
from dataclasses import dataclass, field
from typing import Any


@dataclass
class ScreenPress:
    """A press on the screen, waiting for the cell's answer."""

    message: str
    task: str | None
    answer: asyncio.Future[dict[str, Any]] | None = field(default=None, repr=False)
    loop: asyncio.AbstractEventLoop | None = field(default=None, repr=False)
    via: str = "screen"

    def answered(self, result: str, code: int, reason: str) -> None:
        """From the scan thread: hand the answer to the waiting request."""
        fut, loop = self.answer, self.loop
        if fut is None or loop is None:
            return

        def _set() -> None:
            if not fut.done():
                fut.set_result({"result": result, "code": code, "reason": reason})
        loop.call_soon_threadsafe(_set)
