"""The operator screen's server (DESIGN §8, §12): aiohttp on a thread and event loop of its own.

The scan publishes an immutable `ScreenState` after each scan; the server keeps the last one,
answers `GET /state` with it and pushes it to every `/ws` client when it changed (on the
server's loop, woken from the scan thread with `call_soon_threadsafe`: the scan never waits
for a socket). `POST /press` takes a message (`{"message", "task"}`) into a queue the bus
world drains at its next scan, exactly where a panel press enters, and waits up to a second
for the cell's answer (after that: "no_answer", and a late answer still shows on the page).
Bound to 127.0.0.1 input is open; bound elsewhere it needs `Authorization: Bearer <token>`
with the token file's content, and without a token file the screen is view-only there.
"""

from __future__ import annotations

import asyncio
import hmac
import json
import queue
import threading
from collections.abc import Callable
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # aiohttp is imported when the screen is served: a start without it is faster
    from aiohttp import web

from cellctl.logs import get_logger
from cellctl.runtime.faces.screen_state import ScreenState
from cellctl.runtime.ports.screen_press import ScreenPress
from drivers.panel_contract import MESSAGE_ROLES

ANSWER_WAIT_S = 1.0  # as the panel driver's: then "no answer, try again" (§12)
LOOPBACK = ("127.0.0.1", "localhost", "::1")
log = get_logger("cellctl.runtime.faces.screen", agent="human")


class ScreenConfigError(ValueError):
    """A `[screen]` that cannot be served (bad token file, port taken)."""


def read_token(path: str | Path) -> str:
    """The token file's content; it must be readable by its owner only (chmod 600)."""
    p = Path(path)
    try:
        mode = p.stat().st_mode
        text = p.read_text(encoding="utf-8").strip()
    except OSError as e:
        raise ScreenConfigError(f"screen.token_file: cannot read {p}: {e}") from e
    if mode & 0o077:
        raise ScreenConfigError(f"screen.token_file: {p} is readable by others "
                                f"(mode {mode & 0o777:o}); chmod 600 it")
    if len(text) < 16:
        raise ScreenConfigError(f"screen.token_file: {p}: the token is shorter than 16 "
                                "characters")
    return text


class ScreenServer:
    def __init__(self, bind: str = "127.0.0.1", port: int = 8080,
                 token: str | None = None) -> None:
        self.bind = bind
        self.port = port
        self.token = token
        self.inputs = bind in LOOPBACK or token is not None
        self.presses: queue.SimpleQueue[ScreenPress] = queue.SimpleQueue()
        self.on_press: Callable[[], None] | None = None  # a touch queued: wakes the scan
        self._state = ScreenState(inputs=self.inputs)
        self._state_json = json.dumps(self._state.to_json() | {"inputs": self.inputs})
        self._clients: set[web.WebSocketResponse] = set()
        self._loop: asyncio.AbstractEventLoop | None = None
        self._runner: web.AppRunner | None = None
        self._thread: threading.Thread | None = None
        self._ready = threading.Event()
        self._error: BaseException | None = None
        self._stop: asyncio.Event | None = None
        self.pushes = 0

    @classmethod
    def from_cell(cls, screen: dict[str, Any], base: Path | None = None) -> ScreenServer:
        token = None
        if screen.get("token_file"):
            p = Path(str(screen["token_file"]))
            if not p.is_absolute() and base is not None:
                p = base / p
            token = read_token(p)
        return cls(str(screen.get("bind", "127.0.0.1")), int(screen.get("port", 8080)), token)

    # the scan's side ------------------------------------------------------------------------
    def publish(self, state: ScreenState) -> None:
        """The scan's latest value; pushed to the pages when it changed (never blocks)."""
        if state == self._state:
            return
        self._state = state
        text = json.dumps(state.to_json() | {"inputs": self.inputs})
        self._state_json = text
        loop = self._loop
        if loop is not None and self._clients:
            loop.call_soon_threadsafe(self._push, text)

    def take_presses(self) -> list[ScreenPress]:
        out = []
        while True:
            try:
                out.append(self.presses.get_nowait())
            except queue.Empty:
                return out

    # the server's thread ----------------------------------------------------------------------
    def start(self, timeout_s: float = 10.0) -> None:
        self._thread = threading.Thread(target=self._run, name="screen", daemon=True)
        self._thread.start()
        if not self._ready.wait(timeout_s):
            raise ScreenConfigError("the operator screen did not start in time")
        if self._error is not None:
            raise ScreenConfigError(f"screen: cannot serve on {self.bind}:{self.port}: "
                                    f"{self._error}") from self._error

    def close(self) -> None:
        loop, stop = self._loop, self._stop
        if loop is not None and stop is not None and not loop.is_closed():
            loop.call_soon_threadsafe(stop.set)
        if self._thread is not None:
            self._thread.join(5.0)

    def _run(self) -> None:
        try:
            asyncio.run(self._main())
        except BaseException as e:  # noqa: BLE001 - reported to start() or logged
            if not self._ready.is_set():
                self._error = e
                self._ready.set()
            else:
                log.exception("operator screen stopped", reason=str(e))

    async def _main(self) -> None:
        from aiohttp import web

        self._loop = asyncio.get_running_loop()
        self._stop = asyncio.Event()
        app = web.Application()
        app.router.add_get("/", self._page)
        app.router.add_get("/state", self._get_state)
        app.router.add_get("/ws", self._ws)
        app.router.add_post("/press", self._press)
        self._runner = web.AppRunner(app, access_log=None)
        await self._runner.setup()
        site = web.TCPSite(self._runner, self.bind, self.port)
        await site.start()
        if self._runner.addresses:
            self.port = int(self._runner.addresses[0][1])
        log.info("operator screen serving", bind=self.bind, port=self.port,
                 inputs=self.inputs)
        self._ready.set()
        try:
            await self._stop.wait()
        finally:
            for ws in list(self._clients):
                await ws.close()
            await self._runner.cleanup()

    def _push(self, text: str) -> None:
        if text != self._state_json:
            return  # a newer value is on its way
        self.pushes += 1
        for ws in list(self._clients):
            if ws.closed:
                self._clients.discard(ws)
                continue
            asyncio.ensure_future(self._send(ws, text))

    async def _send(self, ws: web.WebSocketResponse, text: str) -> None:
        try:
            await ws.send_str(text)
        except (ConnectionError, RuntimeError):
            self._clients.discard(ws)

    # handlers ------------------------------------------------------------------------------
    async def _page(self, request: web.Request) -> web.Response:
        from aiohttp import web
        html = resources.files("cellctl.runtime.faces").joinpath("screen.html").read_text("utf-8")
        return web.Response(text=html, content_type="text/html",
                            headers={"Cache-Control": "no-store"})

    async def _get_state(self, request: web.Request) -> web.Response:
        from aiohttp import web
        return web.Response(text=self._state_json, content_type="application/json",
                            headers={"Cache-Control": "no-store"})

    async def _ws(self, request: web.Request) -> web.WebSocketResponse:
        from aiohttp import WSMsgType, web
        ws = web.WebSocketResponse(heartbeat=10.0)
        await ws.prepare(request)
        self._clients.add(ws)
        try:
            await ws.send_str(self._state_json)
            async for msg in ws:  # the page sends nothing; presses go by POST
                if msg.type == WSMsgType.ERROR:
                    break
        finally:
            self._clients.discard(ws)
        return ws

    def _authorised(self, request: web.Request) -> str | None:
        """None when the press may enter, else why not."""
        if self.bind in LOOPBACK:
            return None
        if self.token is None:
            return "view-only: this screen is bound to another address without a token file"
        got = request.headers.get("Authorization", "")
        if not hmac.compare_digest(got.encode(), f"Bearer {self.token}".encode()):
            return "a valid Authorization: Bearer token is needed"
        return None

    async def _press(self, request: web.Request) -> web.Response:
        from aiohttp import web
        why = self._authorised(request)
        if why is not None:
            log.warning("screen press refused", reason=why, peer=request.remote)
            status = 403 if self.token is None else 401
            return web.json_response({"error": why}, status=status)
        try:
            body = await request.json()
            message, task = body.get("message"), body.get("task")
        except (ValueError, AttributeError):
            return web.json_response({"error": "the body must be a JSON object "
                                      "{\"message\", \"task\"}"}, status=400)
        if message not in MESSAGE_ROLES or not (task is None or isinstance(task, str)):
            return web.json_response({"error": f"message must be one of {', '.join(MESSAGE_ROLES)}"
                                      " and task a task name or null"}, status=400)
        loop = asyncio.get_running_loop()
        p = ScreenPress(message, task or None, loop.create_future(), loop)
        self.presses.put(p)
        if self.on_press is not None:
            self.on_press()
        log.info("screen press", message=message, task=task)
        try:
            assert p.answer is not None
            answer = await asyncio.wait_for(asyncio.shield(p.answer), ANSWER_WAIT_S)
        except TimeoutError:
            answer = {"result": "no_answer", "code": 5,
                      "reason": "no answer in time: try again"}
        return web.json_response(answer)
