"""`bench` parts `bus` and `scan`: the controller with its buses live (DESIGN §9).

One session over loopback: the CAN hub and the simulated UR10e as processes, the controller
(`cellctl run`'s, in this process, real time, journaling as the service does) and, in a
thread, a stand-in panel node of the bench's own on python-can's socketcand client
(operational heartbeat, button frames, and an ear for the controller's heartbeat and display).
First job (100 tasks of its own, 6 in a quick run): the human holds every task and delegates
them one by one while the robot is idle; each press to the execute written on Modbus is one
`bus` sample (both ends timed on this process's monotonic clock). Second job: a 20-task job
planned by the paper's plain model under a 2 s deadline in the planning worker; while it is
solved the scans' lateness (`scan`) and the controller's heartbeat gaps are measured; then the
controller stops.
"""

from __future__ import annotations

import random
import statistics
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import can

from cellctl.core.cellfile import load_cell
from cellctl.core.scheduler.given import given_plan
from drivers.panel_codec import ButtonCommand, CellState, Display, PanelCodec, Reply

NODE = 0x15
PRESSES = 100  # a full run's presses: its p99 is then the second slowest, not the slowest
_cache: dict[bool, dict[str, Any]] = {}


def _pct(xs: list[float], q: float) -> float:
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(q * (len(xs) - 1) + 0.5))] if xs else float("nan")


def _cell_text(n_delegate: int, seed: int = 5, presses: int = 0) -> str:
    """The bench's cell: JP, 20 tasks (the first `n_delegate` a long human task and a short
    robot one); JD, the first `n_delegate` of them, or with `presses` that many tasks
    D1… of that kind of their own (a p99 needs more presses than JP has tasks)."""
    rng = random.Random(seed)
    out = ['[cell]\nname = "bench-bus"\nscan_period_ms = 10\n',
           '[assignment]\nsolver = "cbc"\ntime_limit_s = 2.0\nformulation = "plain"\n']
    names = [f"T{i}" for i in range(1, 21)]
    for i, t in enumerate(names, start=1):
        if i <= n_delegate:  # the delegated ones: a long human task, a short robot one
            h, r, after = 60.0, 0.3, []
        else:
            h, r = rng.randint(5, 30), rng.randint(5, 30)
            after = [f"T{j}" for j in range(n_delegate + 1, i) if rng.random() < 0.12]
        out.append(f'[tasks.{t}]\nrobot = {{ cost = {rng.uniform(0.1, 0.5):.2f}, time = {r}, '
                   f'program = {i} }}\nhuman = {{ cost = {rng.uniform(0.1, 0.5):.2f}, '
                   f'time = {h} }}\nafter = {after!r}\n'.replace("'", '"'))
    jd = [f"T{i}" for i in range(1, n_delegate + 1)]
    if presses:
        jd = [f"D{i}" for i in range(1, presses + 1)]
        out += [f'[tasks.{t}]\nrobot = {{ cost = 0.2, time = 0.3, program = {20 + i} }}\n'
                f'human = {{ cost = 0.3, time = 60 }}\n' for i, t in enumerate(jd, start=1)]
    out.append(f'[jobs.JD]\ntasks = {jd!r}\n[jobs.JP]\ntasks = {names!r}\n'.replace("'", '"'))
    out.append('[shift]\njobs = ["JD", "JP"]\n')
    return "\n".join(out)


class _Panel(threading.Thread):
    """The bench's panel node: heartbeat, presses, and an ear on the controller."""

    def __init__(self, port: int) -> None:
        super().__init__(daemon=True, name="bench-panel")
        self.codec = PanelCodec(NODE, 0x01)
        self.bus = can.Bus(interface="socketcand", host="127.0.0.1", port=port,
                           channel="can0", tcp_tune=True)  # a press not held back by Nagle
        self.display: Display | None = None
        self.replies: list[Reply] = []
        self.beats: list[float] = []
        self.stop = threading.Event()
        self._lock = threading.Lock()
        self._next_hb = 0.0

    def run(self) -> None:
        while not self.stop.is_set():
            now = time.monotonic()
            if now >= self._next_hb:
                self._next_hb = now + 0.2
                self.bus.send(can.Message(arbitration_id=0x700 + NODE, data=b"\x05",
                                          is_extended_id=False))
            msg = self.bus.recv(timeout=0.01)
            if msg is None:
                continue
            if msg.arbitration_id == 0x701:
                self.beats.append(time.monotonic())
                continue
            try:
                frame = self.codec.decode(msg.arbitration_id, msg.data)
            except Exception:  # noqa: BLE001 - not ours
                continue
            with self._lock:
                if isinstance(frame, Display):
                    self.display = frame
                elif isinstance(frame, Reply):
                    self.replies.append(frame)

    def press(self, command: ButtonCommand, seq: int) -> float:
        arb, data = self.codec.encode_button(int(command), 0, seq) \
            if hasattr(self.codec, "encode_button") else (
            0x180 + NODE, bytes([int(command), 0, 0, seq & 0xFF, 1]))
        self.bus.send(can.Message(arbitration_id=arb, data=data, is_extended_id=False))
        return time.monotonic()

    def shown(self) -> Display | None:
        with self._lock:
            return self.display

    def close(self) -> None:
        self.stop.set()
        self.join(2)
        self.bus.shutdown()


def _wait(cond: Any, timeout: float) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.002)
    return False


def session(quick: bool, cache: bool = True) -> dict[str, Any]:
    """One live run over the buses (`cache`: the figures of an earlier run, if any)."""
    if cache and quick in _cache:
        return _cache[quick]
    from cellctl.runtime.service.controller import Controller
    from cellctl.runtime.service.journal import Journal
    from cellctl.runtime.sim.buscell import SimProcess

    n = 6 if quick else 20
    presses = n if quick else PRESSES
    tmp = tempfile.TemporaryDirectory(prefix="cellctl-bench-bus-")
    d = Path(tmp.name)
    base = d / "cell.toml"
    base.write_text(_cell_text(n, presses=presses), encoding="utf-8")
    procs: list[SimProcess] = []
    try:
        hub = SimProcess(["sim-bus", "--port", "0"], d)
        procs.append(hub)
        robot = SimProcess(["sim-robot", "--cell", str(base), "--port", "0",
                            "--dashboard-port", "0"], d)
        procs.append(robot)
        wired = d / "wired.toml"
        wired.write_text(base.read_text() + f"""
[robot]
host = "127.0.0.1"
modbus_port = {robot.info["port"]}
dashboard_port = {robot.info["dashboard_port"]}
[panel]
interface = "socketcand"
host = "127.0.0.1"
port = {hub.info["port"]}
channel = "can0"
node_id = {NODE}
sdo_setup = false
""", encoding="utf-8")  # the stand-in node has no SDO server: its set-up would only time out
        cell = load_cell(wired)
        jd = list(cell.jobs["JD"].tasks)

        def pinned(c: Any, job: str, state: Any) -> Any:
            return given_plan(c, job, [jd], [[]], state) if job == "JD" else None

        panel = _Panel(hub.info["port"])
        panel.start()
        journal = Journal.open(d / "journal.sqlite", cell)  # as `cellctl run`: FULL commits
        ctl = Controller(cell, first_plan=pinned, journal=journal)
        try:
            ctl.start(20.0, lambda *_: None)
            result: dict[str, Any] = {
                "requests0": (ctl.driver.counters["requests"], time.monotonic())}
            driver = threading.Thread(target=_operate, args=(ctl, panel, presses, result),
                                      daemon=True)
            driver.start()
            ctl.run()
            driver.join(5)
        finally:
            ctl.close()
            panel.close()
        out = _figures(ctl, panel, result)
    finally:
        for p in reversed(procs):
            p.stop()
        tmp.cleanup()
    if cache:
        _cache[quick] = out
    return out


def _operate(ctl: Any, panel: _Panel, n: int, result: dict[str, Any]) -> None:
    """Press DELEGATE n times (robot idle each time), then DONE for the rest; watch the
    second job's planning, and stop the controller once its plan is in."""
    presses: list[float] = []
    seq = 0

    def shown() -> Display:
        return panel.shown() or Display(task=0)

    def robot_idle() -> bool:  # the robot free: a delegate is executed at once
        return (ctl.runner.robot.ready and not ctl.poller.pending.inflight
                and not ctl.poller.state.busy)

    for _ in range(n):
        if not _wait(lambda: shown().task and robot_idle()
                     and shown().cell_state == CellState.RUNNING, 30.0):
            break
        time.sleep(0.05)
        seq += 1
        written = len(ctl.poller.written_log)
        t = panel.press(ButtonCommand.DELEGATE, seq)
        if _wait(lambda w=written: len(ctl.poller.written_log) > w, 5.0):
            presses.append(ctl.poller.written_log[-1][1] - t)
        _wait(lambda: robot_idle() and shown().robot_task == 0, 10.0)
    result["presses"] = presses
    n0, t0 = result["requests0"]
    result["requests_per_s"] = (ctl.driver.counters["requests"] - n0) / max(
        1e-9, time.monotonic() - t0)  # Modbus requests (reads + writes) while the job ran
    _wait(lambda: shown().cell_state == CellState.PLANNING and shown().job == 2 or
          ctl.runner.cellchart.is_job_planning(), 60.0)
    t0, scans0 = time.monotonic(), len(ctl.runner.stats.lateness)
    _wait(lambda: not ctl.runner.cellchart.is_job_planning(), 30.0)
    t1 = time.monotonic()
    late = list(ctl.runner.stats.lateness)[scans0:]
    result.update(plan_s=t1 - t0, late=late, window=(t0, t1))
    ctl.stop("abort")


def _figures(ctl: Any, panel: _Panel, r: dict[str, Any]) -> dict[str, Any]:
    press_ms = [x * 1e3 for x in r.get("presses", [])]
    t0, t1 = r.get("window", (0.0, 0.0))
    beats = panel.beats
    gaps = [b - a for a, b in zip(beats, beats[1:], strict=False)]
    gaps_plan = [b - a for a, b in zip(beats, beats[1:], strict=False) if b >= t0 and a <= t1]
    late_ms = [x * 1e3 for x in r.get("late", [])]
    all_ms = [x * 1e3 for x in ctl.runner.stats.lateness]
    return {
        "bus": {"button_to_command_ms_p50": statistics.median(press_ms) if press_ms else None,
                "button_to_command_ms_p99": _pct(press_ms, 0.99) if press_ms else None,
                "button_to_command_ms_max": max(press_ms) if press_ms else None,
                "modbus_requests_per_s": round(r.get("requests_per_s", 0.0), 1),
                "presses": len(press_ms)},
        "scan": {"period_ms": ctl.cell.scan_period_ms, "plan_solving_s": round(r.get("plan_s",
                                                                                    0.0), 3),
                 "jitter_p99_ms": _pct(late_ms, 0.99) if late_ms else None,
                 "jitter_p99_ms_session": _pct(all_ms, 0.99) if all_ms else None,
                 "jitter_max_ms": max(late_ms) if late_ms else None,
                 "overruns": ctl.runner.stats.overruns,
                 "heartbeat_gap_max_ms": round(max(gaps_plan) * 1e3, 1) if gaps_plan else None,
                 "heartbeat_gap_max_ms_session": round(max(gaps) * 1e3, 1) if gaps else None},
    }


def run(quick: bool) -> dict[str, Any]:
    return session(quick)["bus"]
