"""Wire-level tests of `cellctl sim-bus`: raw sockets and python-can's own socketcand client.

The hub must greet, open, enter raw mode, and forward every frame to every *other* client in
socketcand's `< frame ID SEC.USEC HEX >` form — standard and extended ids, DLC 0, bursts in
order — and survive garbage and clients that vanish.
"""

from __future__ import annotations

import re
import socket
import time
from typing import Any

import can

FRAME = re.compile(r"< frame ([0-9A-F]+) (\d+)\.(\d{6}) ([0-9A-F]*) >")


class Raw:
    """A raw TCP client speaking socketcand's ASCII protocol."""

    def __init__(self, port: int) -> None:
        self.s = socket.create_connection(("127.0.0.1", port), timeout=3)
        self.buf = b""

    def expect(self, text: str) -> None:
        got = self.read_message()
        assert got == text, got

    def read_message(self, timeout: float = 3.0) -> str:
        deadline = time.monotonic() + timeout
        while b">" not in self.buf:
            self.s.settimeout(max(0.01, deadline - time.monotonic()))
            chunk = self.s.recv(4096)
            assert chunk, "hub closed the connection"
            self.buf += chunk
        end = self.buf.index(b">") + 1
        msg, self.buf = self.buf[:end].decode(), self.buf[end:]
        return msg.strip()

    def silent(self, wait: float = 0.2) -> bool:
        self.s.settimeout(wait)
        try:
            data = self.s.recv(4096)
        except TimeoutError:
            return not self.buf
        self.buf += data
        return False

    def send(self, text: str | bytes) -> None:
        self.s.sendall(text.encode() if isinstance(text, str) else text)

    def join(self, channel: str = "can0") -> Raw:
        self.expect("< hi >")
        self.send(f"< open {channel} >")
        self.expect("< ok >")
        self.send("< rawmode >")
        self.expect("< ok >")
        time.sleep(0.08)  # the hub lets a new raw client join a moment after its `< ok >`
        return self

    def close(self) -> None:
        self.s.close()


def socketcand(port: int) -> can.BusABC:
    bus = can.Bus(interface="socketcand", channel="can0", host="127.0.0.1", port=port)
    time.sleep(0.08)
    return bus


def test_greeting_open_rawmode_and_forwarding_format(hub: Any) -> None:
    a, b = Raw(hub.info["port"]).join(), Raw(hub.info["port"]).join()
    try:
        a.send("< send 195 8 1 2 0 7 0 0 0 0 >")
        m = FRAME.fullmatch(b.read_message())
        assert m is not None
        assert m.group(1) == "195" and m.group(4) == "0102000700000000"
        assert abs(int(m.group(2)) - time.time()) < 5
        assert a.silent()  # no echo to the sender
        a.send("< send 1ABCDEF0 2 a b >")  # extended id: 8 hex digits
        assert b.read_message().startswith("< frame 1ABCDEF0 ")
        a.send("< send 7ff 0  >")  # DLC 0, as python-can writes it (two spaces)
        m = FRAME.fullmatch(b.read_message())
        assert m is not None and m.group(1) == "7FF" and m.group(4) == ""
    finally:
        a.close()
        b.close()


def test_garbage_and_invalid_sends_are_survived(hub: Any) -> None:
    a, b = Raw(hub.info["port"]).join(), Raw(hub.info["port"]).join()
    try:
        a.send(b"\x00\xff garbage without brackets\n")
        a.send("< send 800 1 1 >")  # 11-bit id out of range
        a.send("< send 123 9 1 2 3 4 5 6 7 8 9 >")  # DLC 9
        a.send("< send 123 2 1 >")  # DLC says 2, one byte given
        a.send("< send xyz 1 1 >")
        a.send("< < send 123 1 1 >")  # a broken message before a good one
        a.send("<" + "x" * 400)  # too long, never closed
        a.send(">")
        a.send("< frobnicate >")
        a.send("< send 124 1 5 >")
        msgs = [b.read_message(), b.read_message()]
        assert [FRAME.fullmatch(x).group(1) for x in msgs] == ["123", "124"]  # type: ignore[union-attr]
        assert b.silent()
        c = Raw(hub.info["port"]).join()  # the hub still takes new clients
        a.send("< send 125 0  >")
        assert FRAME.fullmatch(c.read_message()).group(1) == "125"  # type: ignore[union-attr]
        c.close()
    finally:
        a.close()
        b.close()
    assert hub.p.poll() is None


def test_no_frames_before_rawmode_or_on_other_channels(hub: Any) -> None:
    port = hub.info["port"]
    a = Raw(port).join("can0")
    other = Raw(port).join("can1")
    half = Raw(port)
    try:
        half.expect("< hi >")
        half.send("< open can0 >")
        half.expect("< ok >")
        a.send("< send 100 1 1 >")
        assert half.silent() and other.silent()
    finally:
        for r in (a, other, half):
            r.close()


def test_python_can_clients_burst_in_order_without_self_echo(hub: Any) -> None:
    port = hub.info["port"]
    tx, rx1, rx2 = socketcand(port), socketcand(port), socketcand(port)
    try:
        n = 600
        sent = []
        for i in range(n):
            ext = i % 5 == 0
            arb = (0x10000 + i) if ext else (i % 0x7FF)
            data = bytes([i & 0xFF, (i >> 8) & 0xFF])[: i % 3]
            sent.append((arb, ext, data))
            tx.send(can.Message(arbitration_id=arb, is_extended_id=ext, data=data))
        for rx in (rx1, rx2):
            got = []
            deadline = time.monotonic() + 60  # a hang guard
            while len(got) < n and time.monotonic() < deadline:
                m = rx.recv(0.5)
                if m is not None:
                    got.append((m.arbitration_id, m.is_extended_id, bytes(m.data)))
            assert got == sent
        assert tx.recv(0.2) is None  # the sender hears nothing of its own
    finally:
        for b in (tx, rx1, rx2):
            b.shutdown()


def test_vanishing_clients_do_not_disturb_the_others(hub: Any) -> None:
    port = hub.info["port"]
    tx, rx = socketcand(port), socketcand(port)
    ghosts = [Raw(port).join() for _ in range(3)]
    try:
        ghosts[0].s.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, b"\x01\x00\x00\x00" * 2)
        for i, g in enumerate(ghosts):
            if i == 1:
                tx.send(can.Message(arbitration_id=0x300, is_extended_id=False, data=b"\x01"))
            g.close()  # one with a reset, the others mid-stream
        for i in range(50):
            tx.send(can.Message(arbitration_id=0x301, is_extended_id=False, data=bytes([i])))
        got = []
        deadline = time.monotonic() + 60  # a hang guard
        while len(got) < 51 and time.monotonic() < deadline:
            m = rx.recv(0.5)
            if m is not None:
                got.append(m.data[0])
        assert got == [1] + list(range(50))
    finally:
        tx.shutdown()
        rx.shutdown()
    assert hub.p.poll() is None


def test_a_frame_sent_as_a_client_joins_is_not_lost(hub: Any) -> None:
    # a CANopen master answers a node's boot-up at once: whatever the bus carries after a
    # client's rawmode `< ok >` must reach it, in order, even in the hub's first moments
    port = hub.info["port"]
    master = can.Bus(interface="socketcand", channel="can0", host="127.0.0.1", port=port)
    try:
        for n in range(3):
            node = can.Bus(interface="socketcand", channel="can0", host="127.0.0.1", port=port)
            try:
                for i in range(3):
                    master.send(can.Message(arbitration_id=0x000, data=bytes([1, n, i]),
                                            is_extended_id=False))
                got = [node.recv(2.0) for _ in range(3)]
                assert [bytes(m.data) if m else None for m in got] == [
                    bytes([1, n, i]) for i in range(3)]
            finally:
                node.shutdown()
    finally:
        master.shutdown()
