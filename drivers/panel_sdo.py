"""The controller's optional SDO set-up of the panel (DESIGN §7.2): its heartbeat producer
time (0x1017) and its consumer of the controller's heartbeat (0x1016:1). A panel without SDO,
or one that refuses, is still driven: the set-up only logs and counts.

It runs in a thread of its own (`start`), because canopen's SDO client waits for each answer;
while it runs, the link feeds SDO answers straight to the client. In-process, where the node
answers at once, `run` is called in the driver's step.
"""

from __future__ import annotations

import struct
import threading
from collections.abc import Callable

import canopen

from cellctl.logs import get_logger
from drivers.panel_events import Counters
from drivers.panel_link import Link

PRODUCER_INDEX, CONSUMER_INDEX = 0x1017, 0x1016

log = get_logger("cellctl.drivers.panel", agent="human")


class PanelSetup:
    """One set-up at a time, started on each boot-up of the panel."""

    def __init__(self, remote: canopen.RemoteNode, link: Link, counters: Counters,
                 controller: int, heartbeat_ms: int, consumer_ms: int) -> None:
        self.remote = remote
        self.link = link
        self.counters = counters
        self.writes = ((PRODUCER_INDEX, 0, struct.pack("<H", heartbeat_ms)),
                       (CONSUMER_INDEX, 1,
                        struct.pack("<I", (controller << 16) | (consumer_ms & 0xFFFF))))
        self.stop = threading.Event()
        self.configured = False  # the keypad's: all steps checked good (the panel's: never)
        self._thread: threading.Thread | None = None

    def start(self) -> None:
        if self._thread is not None and self._thread.is_alive():
            return
        self._thread = threading.Thread(target=self.run, name="panel-sdo", daemon=True)
        self._thread.start()

    def join(self, timeout: float = 5.0) -> None:
        self.stop.set()
        if self._thread is not None:
            self._thread.join(timeout)

    def run(self) -> None:
        self.link.direct_ids = frozenset({self.remote.sdo.tx_cobid})  # to the SDO client
        try:
            for index, sub, data in self.writes:
                if self.stop.is_set():
                    return
                try:
                    self.remote.sdo.download(index, sub, data)
                except Exception as e:  # noqa: BLE001 - no SDO server, an abort: drive it anyway
                    self.counters.bump("sdo_failures")
                    log.info("panel SDO set-up not taken", index=f"{index:#06x}", sub=sub,
                             reason=f"{type(e).__name__}: {e}")
                    return
                self.counters.bump("sdo_writes")
        finally:
            self.link.direct_ids = frozenset()  # otherwise an SDO frame is one we ignore
        log.info("panel configured over SDO", writes=len(self.writes))


class KeypadSetup(PanelSetup):
    """The keypad profile's set-up (DESIGN §7.2): each PDO the controller uses written from
    the EDS over SDO (0x1400+/0x1600+, 0x1800/0x1A00: canopen's `PdoMap.save`, which disables
    the PDO, writes the mapping and enables it again) and read back, then the heartbeat
    consumer (0x1016) and producer (0x1017) — last, since many keypads say nothing until
    0x1017 is set. Each step is checked and reported; a step the device refuses is reported
    and the next one tried (the EDS's defaults then stand); no SDO answer at all stops it."""

    def __init__(self, remote: canopen.RemoteNode, link: Link, counters: Counters,
                 controller: int, heartbeat_ms: int, consumer_ms: int, maps: list,
                 report: Callable[[list[dict[str, object]]], None]) -> None:
        super().__init__(remote, link, counters, controller, heartbeat_ms, consumer_ms)
        self.maps = maps
        self.report = report

    def run(self) -> None:
        self.link.direct_ids = frozenset({self.remote.sdo.tx_cobid})
        steps: list[dict[str, object]] = []
        try:
            for m in self.maps:
                if self.stop.is_set():
                    return
                name = m.name
                try:
                    m.save()
                    got = self._read_back(m)
                    want = [v.index << 16 | v.subindex << 8 | v.length for v in m.map]
                    ok = got == (int(m.cob_id), want)
                    steps.append({"step": f"{name} mapping", "ok": ok,
                                  "detail": f"COB-ID {got[0]:#x}, {len(got[1])} objects"
                                  + ("" if ok else f" (wanted {int(m.cob_id):#x}, {want})")})
                except canopen.SdoAbortedError as e:
                    steps.append({"step": f"{name} mapping", "ok": False,
                                  "detail": f"refused: {e}"})
                except canopen.SdoCommunicationError as e:
                    steps.append({"step": f"{name} mapping", "ok": False,
                                  "detail": f"no SDO answer: {e}"})
                    return
            for index, sub, data in reversed(self.writes):  # consumer first, producer last
                step = f"{index:#06x}:{sub}"
                try:
                    self.remote.sdo.download(index, sub, data)
                    back = self.remote.sdo.upload(index, sub)
                    ok = back[:len(data)] == data
                    steps.append({"step": step, "ok": ok, "detail": back.hex()})
                    self.counters.bump("sdo_writes")
                except canopen.SdoAbortedError as e:
                    steps.append({"step": step, "ok": False, "detail": f"refused: {e}"})
                    self.counters.bump("sdo_failures")
                except canopen.SdoCommunicationError as e:
                    steps.append({"step": step, "ok": False, "detail": f"no SDO answer: {e}"})
                    self.counters.bump("sdo_failures")
                    return
            self.configured = all(bool(s["ok"]) for s in steps)
        finally:
            self.link.direct_ids = frozenset()
            for s in steps:
                (log.info if s["ok"] else log.warning)("keypad set-up step", **s)
            if steps:
                self.report(steps)

    def _read_back(self, m: object) -> tuple[int, list[int]]:
        com, mapping = m.com_record, m.map_array  # type: ignore[attr-defined]
        cob = int(com[1].raw) & 0x1FFFFFFF
        n = int(mapping[0].raw)
        return cob, [int(mapping[i].raw) for i in range(1, n + 1)]
