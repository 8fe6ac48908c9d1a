"""The robot driver's reads of the robot: the (re)connect with its readback, and each scan
128–139 every poll, mode and stop flags every other poll (and before a send), the pose now
and then; the faults they imply, with their kind (DESIGN §7.1) — one concept apart from
the handshake's writes: what the robot says about its readiness."""

from __future__ import annotations

from typing import TYPE_CHECKING

from drivers import robot_handshake as rules
from drivers import ur_registers as ur
from drivers.robot_events import (
    FaultKind,
    LinkError,
    RobotConnected,
    RobotFault,
    RobotFaultCleared,
    RobotState,
)
from drivers.robot_follow import follow

if TYPE_CHECKING:
    from drivers.robot import RobotDriver

HEARTBEAT_STALE_S = 1.0
BACKOFF_FIRST_S = 0.1
BACKOFF_MAX_S = 2.0
POSE_EVERY = 25  # read joints and TCP pose every N scans
STATE_EVERY = 2  # robot mode and stop flags every N scans (and before any command is sent)


async def connect(d: RobotDriver, now: float) -> bool:
    """(Re)connect: 132–136 read back first, PC_WATCHDOG_MS written, the command in flight
    decided from what the robot says it has taken (DESIGN §7.1)."""
    if now < d._next_attempt:
        return False
    try:
        await d._open()
        readback = await d._read(ur.READBACK_FIRST, ur.READBACK_COUNT)  # first request
        hs = await d._read(ur.CMD_SEQ, ur.POLL_COUNT)
        if d.watchdog_ms != hs[ur.PC_WATCHDOG_MS - ur.CMD_SEQ]:
            await d._write(ur.PC_WATCHDOG_MS, [d.watchdog_ms])
        d.connected = True
        d._backoff = BACKOFF_FIRST_S
        d._hb_value = None
        d._hb_ticks = 0
        d._flags = None
        d.counters["reconnects"] += 1
        d._events.append(RobotConnected(tuple(readback)))
        d.log.info("robot connected", readback=readback)
        if hs[0] == 0 and hs[ur.ACK_SEQ - ur.CMD_SEQ] == 0:
            d._wrote.clear()  # the robot restarted: its registers are zero again
            d._unsure.clear()
        if not d._contacted:
            await rules.first_contact(d, hs)
            d._contacted = True
        elif not d._wrote:
            rules.note_written(d, ur.CMD_SEQ, hs[:4], landed=True)
        rules.after_reconnect(d, readback, hs[0], now)
        await d._after_connect()
        return True
    except (LinkError, OSError) as e:
        await d._close()
        d._next_attempt = now + d._backoff
        d._backoff = min(BACKOFF_MAX_S, d._backoff * 2)
        d.log.debug("robot connect failed", reason=str(e), retry_in=d._backoff)
        return False


async def poll(d: RobotDriver, now: float) -> None:
    """Read the robot's registers into `d.state`, derive its faults, follow the command."""
    hs = await d._read(ur.HANDSHAKE_FIRST, ur.POLL_COUNT)
    if (d._flags is None or d._scans % STATE_EVERY == 0 or d._queued is not None
            or d._faults):
        mode = (await d._read(ur.ROBOT_MODE, 1))[0]
        power, pstop, estop = await d._read(ur.FLAGS_FIRST, ur.FLAGS_COUNT)
        d._flags = (mode, power, pstop, estop)
    mode, power, pstop, estop = d._flags
    foreign = rules.foreign_write(d, hs)
    if foreign is not None and d._foreign is None:
        d._foreign = foreign
        d.log.error("foreign write to the command registers", reason=foreign)
    joints, tcp = d.state.joints_mrad, d.state.tcp
    if d._scans % POSE_EVERY == 1 or not joints:
        joints = tuple(await d._read(ur.JOINT_FIRST, ur.JOINT_COUNT))
        raw = await d._read(ur.TCP_FIRST, ur.TCP_COUNT)
        tcp = tuple(ur.to_signed(v) for v in raw)  # all six signed (§7.1)
    if hs[ur.STATUS - ur.CMD_SEQ] not in tuple(ur.Status):
        raise ValueError(f"STATUS {hs[ur.STATUS - ur.CMD_SEQ]} is not one of "
                         f"{[int(x) for x in ur.Status]} (DESIGN §7.1)")
    hb = hs[ur.HEARTBEAT - ur.CMD_SEQ]
    if hb != d._hb_value:
        d._hb_ticks += d._hb_value is not None
        d._hb_value, d._hb_changed = hb, now
    age = now - d._hb_changed
    faults: list[str] = [d._foreign] if d._foreign else []
    if mode != ur.RobotMode.RUNNING:
        name = ur.RobotMode(mode).name if mode in tuple(ur.RobotMode) else "unknown"
        faults.append(f"robot mode {name} ({mode}), not RUNNING")
    if not power:
        faults.append("robot power is off")
    if pstop:
        faults.append("protective stop")
    if estop:
        faults.append("emergency stop")
    if age >= HEARTBEAT_STALE_S:
        faults.append(f"robot program heartbeat stale for {age:.1f} s (program not running?)")
    faults.extend(d._extra_faults(bool(pstop or estop or mode != ur.RobotMode.RUNNING)))
    kind: FaultKind = ("emergency_stop" if estop else "protective_stop" if pstop
                       else "not_ready")
    d._set_faults(tuple(faults), d._fault_kind(kind))
    d.state = RobotState(
        connected=True, mode=mode, power_on=bool(power), protective_stop=bool(pstop),
        emergency_stop=bool(estop), heartbeat=hb, heartbeat_age=age,
        cmd_seq=hs[0], ack_seq=hs[4], status=hs[5], status_program=hs[6], progress=hs[7],
        fault_code=hs[8], faults=d._faults, fault_kind=d._kind if d._faults else "",
        joints_mrad=joints, tcp=tcp)
    follow(d)


def set_faults(d: RobotDriver, faults: tuple[str, ...], kind: FaultKind = "not_ready") -> None:
    """The robot's faults now; a new fault withdraws what is not yet taken (§7.1)."""
    if faults == d._faults and (kind == d._kind or not faults):
        return
    # nothing not yet taken may start after a robot fault (§7.1); a broken link is no
    # fault of the robot's: a write that did not land is written again after it
    new_fault = kind != "disconnected" and (not d._faults or d._kind == "disconnected")
    previous, d._faults, d._kind = d._faults, faults, kind
    if faults:
        d._events.append(RobotFault(faults, kind))
        d.log.warning("robot fault", reason="; ".join(faults), kind=kind)
        if new_fault and d._seen_healthy:
            d.withdraw(f"robot fault ({kind}): {'; '.join(faults)}")
    else:
        d._seen_healthy = True
        d._events.append(RobotFaultCleared(previous))
        d.log.info("robot fault cleared", previous="; ".join(previous))
