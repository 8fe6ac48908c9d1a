"""`bench` part `screen` (DESIGN §9): scan → page updated, over a real WebSocket.

The operator screen's server (aiohttp, its own thread and loop) is fed from a thread that
publishes a new state every 10 ms as the scan does, each carrying its publish time; a
WebSocket client — the page's own feed, `/ws` — takes each push and notes when it arrived.
The figure is the 99th percentile of publish → arrival (both on this process's clock), with
the client in another thread, as the page is in another process: the browser's own paint is
not in it.
"""

from __future__ import annotations

import asyncio
import json
import threading
import time
from typing import Any

import aiohttp

from cellctl.runtime.faces.screen import ScreenServer
from cellctl.runtime.faces.screen_state import ScreenState

PERIOD_S = 0.01


def _percentile(xs: list[float], q: float) -> float:
    s = sorted(xs)
    return s[min(len(s) - 1, int(round(q * (len(s) - 1))))]


def run(quick: bool = False) -> dict[str, Any]:
    n = 100 if quick else 500
    server = ScreenServer("127.0.0.1", 0)
    server.start()
    got: dict[int, float] = {}
    ready = threading.Event()

    async def client() -> None:
        async with aiohttp.ClientSession() as s, \
                s.ws_connect(f"http://127.0.0.1:{server.port}/ws") as ws:
            ready.set()
            async for msg in ws:
                arrived = time.perf_counter()
                d = json.loads(msg.data)
                desc = d["human"]["description"]
                if desc.startswith("#"):
                    got[int(desc[1:].split()[0])] = arrived
                if len(got) >= n:
                    return

    t = threading.Thread(target=lambda: asyncio.run(asyncio.wait_for(client(), 60)),
                         daemon=True)
    t.start()
    ready.wait(10)
    time.sleep(0.1)
    sent: dict[int, float] = {}
    deadline = time.perf_counter()
    try:
        for i in range(n):
            deadline += PERIOD_S
            time.sleep(max(0.0, deadline - time.perf_counter()))
            sent[i] = time.perf_counter()
            server.publish(ScreenState(job="J1", level=1, cell_state="running",
                                       human_task=f"T{i % 9 + 1}", description=f"#{i}",
                                       progress=i / n))
        t.join(10)
    finally:
        server.close()
    lat = [(got[i] - sent[i]) * 1000.0 for i in sent if i in got]
    return {"update_ms_p99": round(_percentile(lat, 0.99), 2) if lat else None,
            "update_ms_p50": round(_percentile(lat, 0.5), 2) if lat else None,
            "updates": len(lat), "published": n}
