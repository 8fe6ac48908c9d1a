"""The OPC UA server of the cell (DESIGN §8, §12): asyncua on its own thread and event loop.

It never touches the scan: it reads the latest `CellSnapshot` the scan published (every few
milliseconds, writing only what changed, the scan's wall time as source timestamp), turns the
board's queued events into OPC UA events (faults as alarms with their reason), and puts each
method call into the plant inbox as a request the next scan decides; the caller hears the
answer once the scan's records are committed. A request the scan has not taken within the
time-out is withdrawn (never decided later), so a caller's BadTimeout means nothing was done.

Security by default: SignAndEncrypt with Basic256Sha256 and the Aes policies, the server's
certificate created at first start in the pki folder, user names and passwords from the users
file, two roles; anonymous only where the cell file allows it, as an observer.
"""

from __future__ import annotations

import asyncio
import sys
import threading
import time
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from asyncua import Server, ua

from cellctl import logs
from cellctl.runtime.faces.cell_snapshot import CellEvent, SnapshotBoard
from cellctl.runtime.faces.opcua_alarms import CellAlarms
from cellctl.runtime.faces.opcua_pki import ensure_certificate, trust_validator
from cellctl.runtime.faces.opcua_space import CellSpace, flat
from cellctl.runtime.faces.opcua_users import CellRoles, CellUsers, caller
from cellctl.runtime.ports.plant import METHODS, PlantInbox, PlantRequest

POLL_S = 0.005  # how often the server looks for a newer snapshot (wall seconds)
# values that move every scan (a clock, progress bars) are written at most this often; a
# discrete change (a task, a state, a counter) goes out with the next poll
CONTINUOUS_S = 0.1
CONTINUOUS = {("Job", "CellTime"), ("Human", "Progress"), ("Human", "Remaining"),
              ("Robot", "Progress"), ("Robot", "Remaining"), ("Counters", "HumanIdleTime"),
              ("Counters", "RobotIdleTime")}
# the GIL's hand-over interval while the server shares the process with the scan thread: a
# busy server thread keeps the scan waiting at most this long (CPython's default is 5 ms)
SWITCH_INTERVAL_S = 0.001
ANSWER_TIMEOUT_S = 10.0
SECURE = [ua.SecurityPolicyType.Basic256Sha256_SignAndEncrypt,
          ua.SecurityPolicyType.Aes128Sha256RsaOaep_SignAndEncrypt,
          ua.SecurityPolicyType.Aes256Sha256RsaPss_SignAndEncrypt]
_log = logs.get_logger("cellctl.runtime.opcua")


class OpcuaError(Exception):
    """The server could not start; the message says why (exit 2)."""


@dataclass
class ServerConfig:
    endpoint: str
    users: CellUsers
    pki: Path
    open_endpoint: bool = False  # also a None-security endpoint (sim/demo on 127.0.0.1)
    digest: str = ""
    version: str = ""


class _Pending:
    """A request between the server and the scan: withdrawn on time-out unless taken."""

    def __init__(self, loop: asyncio.AbstractEventLoop) -> None:
        self.loop = loop
        self.future: asyncio.Future[tuple[str, str]] = loop.create_future()
        self.lock = threading.Lock()
        self.state = "waiting"  # waiting | taken | withdrawn

    def take(self) -> bool:
        with self.lock:
            if self.state == "waiting":
                self.state = "taken"
            return self.state == "taken"

    def withdraw(self) -> bool:
        with self.lock:
            if self.state == "waiting":
                self.state = "withdrawn"
            return self.state == "withdrawn"

    def reply(self, status: str, reason: str) -> None:
        def done() -> None:
            if not self.future.done():
                self.future.set_result((status, reason))
        self.loop.call_soon_threadsafe(done)


class PlantServer:
    """Serves one cell's snapshot board and plant inbox over OPC UA."""

    def __init__(self, cell: Any, board: SnapshotBoard, inbox: PlantInbox,
                 config: ServerConfig) -> None:
        self.cell, self.board, self.inbox, self.config = cell, board, inbox, config
        self.space = CellSpace()
        self.alarms = CellAlarms()  # the faults as alarm conditions (AlarmConditionType)
        self._thread: threading.Thread | None = None
        self._ready = threading.Event()
        self._stop: asyncio.Event | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self.error: str | None = None
        self.writes = 0
        self.cpu_s = 0.0  # the server thread's CPU time so far (the bench's figure)

    # the owner's side ---------------------------------------------------------------------
    def start(self, timeout_s: float = 30.0) -> None:
        sys.setswitchinterval(min(sys.getswitchinterval(), SWITCH_INTERVAL_S))
        self._thread = threading.Thread(target=self._main, name="opcua", daemon=True)
        self._thread.start()
        if not self._ready.wait(timeout_s) or self.error is not None:
            self.stop()
            raise OpcuaError(f"OPC UA server on {self.config.endpoint} did not start: "
                             f"{self.error or 'timed out'}")

    def stop(self) -> None:
        if self._loop is not None and self._stop is not None:
            self._loop.call_soon_threadsafe(self._stop.set)
        if self._thread is not None:
            self._thread.join(10)

    # the server's thread -------------------------------------------------------------------
    def _main(self) -> None:
        try:
            asyncio.run(self._serve())
        except Exception as e:  # noqa: BLE001 - reported to the owner, never a dead thread
            self.error = f"{type(e).__name__}: {e}"
            _log.error("opcua server failed", reason=self.error, job=None, level=None,
                       task=None, agent=None)
        finally:
            self._ready.set()

    async def _serve(self) -> None:
        cfg = self.config
        self._loop = asyncio.get_running_loop()
        self._stop = asyncio.Event()
        server = Server(user_manager=cfg.users)
        server.iserver.bind_condition_methods = True  # ConditionRefresh (the alarms)
        await server.init()
        server.set_endpoint(cfg.endpoint)
        server.set_server_name(f"cellctl {self.cell.name}")
        uri = f"urn:cellctl:{self.cell.name}:server"
        await server.set_application_uri(uri)
        policies = SECURE + ([ua.SecurityPolicyType.NoSecurity] if cfg.open_endpoint else [])
        server.set_security_policy(policies, permission_ruleset=CellRoles(cfg.users))
        tokens = [ua.UserNameIdentityToken]
        if cfg.users.anonymous:
            tokens.append(ua.AnonymousIdentityToken)
        server.set_identity_tokens(tokens)
        cert, key = await ensure_certificate(cfg.pki, uri, self.cell.name)
        await server.load_certificate(str(cert))
        await server.load_private_key(str(key))
        validator = await trust_validator(cfg.pki)
        if validator is not None:
            server.set_certificate_validator(validator)
        methods = {m: self._method(m) for m in METHODS}
        await self.space.build(server, self.cell, cfg.digest, cfg.version, methods)
        await self.alarms.build(server, self.space.idx, self.space.cell_node)
        alarms = await server.get_event_generator(ua.ObjectIds.SystemEventType,
                                                  self.space.cell_node)
        notes = await server.get_event_generator(ua.ObjectIds.BaseEventType,
                                                 self.space.cell_node)
        async with server:
            _log.info("opcua server up", endpoint=cfg.endpoint, policies=len(policies),
                      anonymous=cfg.users.anonymous, job=None, level=None, task=None,
                      agent=None)
            self._ready.set()
            await self._publish(server, alarms, notes)

    async def _publish(self, server: Server, alarms: Any, notes: Any) -> None:
        last: dict[tuple[str, str], Any] = {}
        written: dict[tuple[str, str], float] = {}
        seq, due = -1, float("inf")  # due: when a held-back continuous value may go out
        assert self._stop is not None
        while not self._stop.is_set():
            snap = self.board.latest
            if snap.seq != seq or time.monotonic() >= due:
                if snap.seq != seq:
                    await self.alarms.update(snap)
                seq, due = snap.seq, float("inf")
                stamp = datetime.fromtimestamp(snap.wall or time.time(), UTC)
                now = time.monotonic()
                for key, value in flat(snap).items():
                    if last.get(key) == value or key not in self.space.vars:
                        continue
                    if key in CONTINUOUS and now - written.get(key, -1.0) < CONTINUOUS_S:
                        due = min(due, written[key] + CONTINUOUS_S)  # look again then
                        continue
                    last[key], written[key] = value, now
                    nodeid, vtype = self.space.vars[key]
                    dv = ua.DataValue(ua.Variant(value, vtype), SourceTimestamp=stamp,
                                      ServerTimestamp=datetime.now(UTC))
                    await server.write_attribute_value(nodeid, dv)
                    self.writes += 1
            self.cpu_s = time.thread_time()
            for ev in self.board.take_events():
                await self._event(alarms if ev.kind == "fault" else notes, ev)
            try:
                await asyncio.wait_for(self._stop.wait(), POLL_S)
            except TimeoutError:
                pass

    async def _event(self, gen: Any, ev: CellEvent) -> None:
        gen.event.Message = ua.LocalizedText(ev.message)
        gen.event.Severity = ev.severity
        gen.event.SourceName = f"{self.cell.name}/{ev.kind}"
        await gen.trigger(datetime.fromtimestamp(ev.wall, UTC))

    def _method(self, name: str) -> Any:
        async def call(parent: Any, *args: ua.Variant) -> ua.CallMethodResult:
            return await self._call(name, [a.Value for a in args])
        return call

    async def _call(self, method: str, args: list[Any]) -> ua.CallMethodResult:
        user = caller.get() or "anonymous"
        bad = _bad_arguments(method, args)
        if bad is not None:
            _log.warning("opcua call refused", method=method, user=user, reason=bad,
                         job=None, level=None, task=None, agent=None)
            return _result("BadInvalidArgument", bad)
        assert self._loop is not None
        pending = _Pending(self._loop)
        req = PlantRequest(method, tuple(args), user, reply=pending.reply, claim=pending.take)
        self.inbox.put(req)
        try:
            status, reason = await asyncio.wait_for(asyncio.shield(pending.future),
                                                    ANSWER_TIMEOUT_S)
        except TimeoutError:
            if pending.withdraw():
                return _result("BadTimeout", "the cell did not take the request in time "
                               "(start-up checks?): nothing was done")
            status, reason = await pending.future
        return _result(status, reason)


def _bad_arguments(method: str, args: list[Any]) -> str | None:
    """The arguments' shape (the names are the scan's to judge: it journals every call)."""
    if method in ("EnqueueJobs", "StartShift"):
        if len(args) != 1 or not isinstance(args[0], list) \
                or not all(isinstance(j, str) for j in args[0]):
            return f"{method} takes one argument, a list of job names (String[])"
    elif method == "Hold":
        if len(args) != 1 or not isinstance(args[0], str):
            return "Hold takes one argument, the reason (String)"
    elif method == "Release" and args:
        return "Release takes no argument"
    return None


def _result(status: str, reason: str) -> ua.CallMethodResult:
    """The call's status with its reason as the one output argument (also when Bad: a
    client sees why, beside the journal and the log)."""
    res = ua.CallMethodResult()
    res.StatusCode = ua.StatusCode(getattr(ua.StatusCodes, status))
    res.OutputArguments = [ua.Variant(reason, ua.VariantType.String)]
    return res
