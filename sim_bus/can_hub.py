"""The simulated CAN bus: a socketcand-compatible hub on loopback (DESIGN §7.3).

Processes share one bus through python-can's own `socketcand` interface, without kernel
SocketCAN. The hub speaks the raw mode of socketcand's ASCII protocol: greet `< hi >`, take
`< open CH >` and `< rawmode >` (each answered `< ok >`), then `< send ID DLC B0 … >`, and
forward every frame to every *other* raw-mode client on the same channel as
`< frame ID SEC.USEC HEX >`. Garbage and vanishing clients are logged and survived: a hub that
dies with one bad client would take the whole simulated cell down with it.

Faults for tests (our extension of the protocol, from any client, `cellctl sim-bus --bus-off`):
`< busoff SECONDS >` puts the bus off for that long — every raw client gets the error frame
`< error 00000040 SEC.USEC >` (SocketCAN's CAN_ERR_BUSOFF class), no frame is carried, and
`< open CH >` is answered `< error bus-off >` (a restart fails until the bus is back);
`< errorpassive >` sends the error-passive class (CAN_ERR_CRTL) to every raw client.
"""

from __future__ import annotations

import asyncio
import re
import socket
import time
from dataclasses import dataclass, field

from cellctl.logs import get_logger
from sim_bus.asyncio_tasks import cancel, track

DEFAULT_PORT = 29536
MAX_MESSAGE = 256  # longer than any valid `< send … >`: discard
MAX_QUEUE = 20000  # frames waiting for one slow client before it is dropped
RAW_JOIN_DELAY_S = 0.05

log = get_logger("cellctl.sim_bus.hub", agent="bus")

_HEX = re.compile(r"^[0-9A-Fa-f]+$")


@dataclass(eq=False)
class _Client:
    name: str
    writer: asyncio.StreamWriter
    channel: str | None = None
    raw: bool = False  # in raw mode: may send frames
    receiving: bool = False  # joined: frames are forwarded to it
    queue: asyncio.Queue[bytes] = field(default_factory=asyncio.Queue)
    held: list[bytes] = field(default_factory=list)  # frames for it before it has joined
    dropped: bool = False


def _join(client: _Client) -> None:
    """Deliver what the bus carried since its `< ok >`: a node that has sent (a boot-up
    heartbeat, say) must not miss the answer that came at once (an NMT start)."""
    for line in client.held:
        client.queue.put_nowait(line)
    client.held.clear()
    client.receiving = True


@dataclass
class HubCounters:
    clients: int = 0
    frames: int = 0
    garbage: int = 0
    dropped_clients: int = 0
    bus_offs: int = 0
    lost_bus_off: int = 0


def parse_send(body: str) -> tuple[str, bytes] | None:
    """`send ID DLC B0 …` (the text between `<` and `>`) → (normalised id, data) or None."""
    parts = body.split()
    if len(parts) < 3 or parts[0] != "send":
        return None
    ident, dlc_s, data_s = parts[1], parts[2], parts[3:]
    if not _HEX.match(ident) or len(ident) > 8 or not _HEX.match(dlc_s):
        return None
    can_id = int(ident, 16)
    dlc = int(dlc_s, 16)
    extended = len(ident) > 3
    if (not extended and can_id > 0x7FF) or can_id > 0x1FFFFFFF or dlc > 8:
        return None
    if len(data_s) != dlc or not all(_HEX.match(b) and len(b) <= 2 for b in data_s):
        return None
    norm = f"{can_id:08X}" if extended else f"{can_id:03X}"
    return norm, bytes(int(b, 16) for b in data_s)


def frame_line(ident: str, data: bytes, stamp: float) -> bytes:
    """The `< frame ID SEC.USEC HEX >` line a socketcand server sends for a received frame."""
    sec = int(stamp)
    usec = int((stamp - sec) * 1_000_000)
    return f"< frame {ident} {sec}.{usec:06d} {data.hex().upper()} >".encode("ascii")


class CanHub:
    """The hub; `await start()` binds, `await stop()` closes every client."""

    def __init__(self, port: int = DEFAULT_PORT, host: str = "127.0.0.1") -> None:
        if host not in ("127.0.0.1", "localhost", "::1"):
            raise ValueError("the simulated bus binds loopback only")
        self.host = host
        self.port = port
        self.counters = HubCounters()
        self._clients: set[_Client] = set()
        self._server: asyncio.Server | None = None
        self._tasks: set[asyncio.Task[None]] = set()
        self._seq = 0
        self.off_until = 0.0  # monotonic: the bus carries nothing before then (bus-off)

    async def start(self) -> None:
        self._server = await asyncio.start_server(self._serve, self.host, self.port)
        self.port = self._server.sockets[0].getsockname()[1]
        log.info("hub listening", port=self.port)

    async def stop(self) -> None:
        if self._server is not None:
            self._server.close()
        for c in list(self._clients):
            c.writer.close()
        await cancel(self._tasks)
        if self._server is not None:
            await self._server.wait_closed()

    async def serve_forever(self) -> None:
        await self.start()
        assert self._server is not None
        async with self._server:
            await self._server.serve_forever()

    async def _serve(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        track(self._tasks)
        self._seq += 1
        client = _Client(name=f"client{self._seq}", writer=writer)
        self._clients.add(client)
        self.counters.clients += 1
        pump = asyncio.create_task(self._pump(client))
        try:
            writer.write(b"< hi >")
            await writer.drain()
            buf = b""
            while not client.dropped:
                chunk = await reader.read(4096)
                if not chunk:
                    break
                buf = self._consume(client, buf + chunk)
        except (ConnectionError, OSError) as e:
            log.info("client vanished", client=client.name, reason=str(e))
        finally:
            self._clients.discard(client)
            pump.cancel()
            writer.close()
            log.info("client left", client=client.name)

    def _consume(self, client: _Client, buf: bytes) -> bytes:
        """Handle every complete `< … >` message in buf; return the unfinished tail."""
        while True:
            start = buf.find(b"<")
            if start < 0:
                if buf.strip():
                    self._garbage(client, buf)
                return b""
            if buf[:start].strip():
                self._garbage(client, buf[:start])
            buf = buf[start:]
            end = buf.find(b">")
            if end < 0:
                if len(buf) > MAX_MESSAGE:
                    self._garbage(client, buf)
                    return b""
                return buf
            nxt = buf.find(b"<", 1, end)
            if nxt > 0:  # a `<` before the `>`: the first message is broken
                self._garbage(client, buf[:nxt])
                buf = buf[nxt:]
                continue
            self._message(client, buf[1:end])
            buf = buf[end + 1:]

    def _garbage(self, client: _Client, data: bytes) -> None:
        self.counters.garbage += 1
        log.warning("garbage from client", client=client.name, data=data[:60].hex())

    def _message(self, client: _Client, raw: bytes) -> None:
        try:
            body = raw.decode("ascii").strip()
        except UnicodeDecodeError:
            self._garbage(client, raw)
            return
        words = body.split()
        if not words:
            self._garbage(client, raw)
        elif words[0] == "open" and len(words) == 2:
            if time.monotonic() < self.off_until:
                self._reply(client, b"< error bus-off >")
                return
            client.channel = words[1]
            self._reply(client, b"< ok >")
        elif words[0] == "busoff" and len(words) == 2:
            self.bus_off(float(words[1]) if _is_number(words[1]) else 1.0)
            self._reply(client, b"< ok >")
        elif words[0] == "errorpassive" and len(words) == 1:
            self._error_frame("00000004")
            self._reply(client, b"< ok >")
        elif words[0] == "rawmode" and len(words) == 1 and client.channel is not None:
            client.raw = True
            self._reply(client, b"< ok >")
            # python-can reads the `< ok >` with one recv() and compares it whole: a frame
            # forwarded in the same segment would break its handshake, so join a moment later
            # (frames meanwhile are held for it, not lost).
            asyncio.get_running_loop().call_later(RAW_JOIN_DELAY_S, _join, client)
        elif words[0] == "send" and client.raw:
            parsed = parse_send(body)
            if parsed is None:
                self._garbage(client, raw)
            else:
                self._forward(client, *parsed)
        elif words[0] == "echo":
            self._reply(client, b"< echo >")
        else:
            self._garbage(client, raw)

    def bus_off(self, seconds: float) -> None:
        """The bus goes off for `seconds`: the error frame to everyone, then silence."""
        self.counters.bus_offs += 1
        self._error_frame("00000040")
        self.off_until = time.monotonic() + max(0.0, seconds)
        log.warning("bus off", seconds=seconds)

    def _error_frame(self, ident: str) -> None:
        stamp = time.time()
        sec, usec = int(stamp), int((stamp - int(stamp)) * 1_000_000)
        line = f"< error {ident} {sec}.{usec:06d} >".encode("ascii")
        for c in list(self._clients):
            if c.raw and c.receiving and not c.dropped:
                c.queue.put_nowait(line)

    def _reply(self, client: _Client, line: bytes) -> None:
        client.queue.put_nowait(line)

    def _forward(self, sender: _Client, ident: str, data: bytes) -> None:
        if time.monotonic() < self.off_until:
            self.counters.lost_bus_off += 1
            return  # bus-off: nothing is carried
        self.counters.frames += 1
        line = frame_line(ident, data, time.time())
        for c in list(self._clients):
            if c is sender or not c.raw or c.channel != sender.channel or c.dropped:
                continue
            if not c.receiving:
                if len(c.held) < MAX_QUEUE:
                    c.held.append(line)
                continue
            if c.queue.qsize() >= MAX_QUEUE:
                c.dropped = True
                self.counters.dropped_clients += 1
                log.warning("client too slow, dropped", client=c.name)
                c.writer.close()
                continue
            c.queue.put_nowait(line)

    async def _pump(self, client: _Client) -> None:
        """Write a client's queued lines in order, batching what is already waiting."""
        try:
            while True:
                lines = [await client.queue.get()]
                while not client.queue.empty() and len(lines) < 512:
                    lines.append(client.queue.get_nowait())
                client.writer.write(b"".join(lines))
                await client.writer.drain()
        except (ConnectionError, OSError):
            client.dropped = True
        except asyncio.CancelledError:
            pass


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def hub_command(port: int, line: str, timeout_s: float = 2.0) -> str:
    """Send one of the hub's fault commands (`< busoff S >`, `< errorpassive >`) to the hub on
    127.0.0.1:`port`; its reply (`< ok >` when taken). OSError: no hub there."""
    with socket.create_connection(("127.0.0.1", port), timeout=timeout_s) as s:
        s.settimeout(timeout_s)
        s.recv(64)  # < hi >
        s.sendall(line.encode("ascii"))
        return s.recv(64).decode("ascii", "replace")
