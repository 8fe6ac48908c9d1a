"""The cell in the plant: `cellctl run` with `[opcua]` against the simulators, watched and fed
by asyncua's own client over a real, encrypted socket (DESIGN §6, §8, §12).

One shift of J2 (the MES queues J1 into it while it runs): the tree browsed by the contract's
browse names, the agents' tasks subscribed and every change seen in the order the journal
has them, the roles and passwords enforced, bad arguments answered with a status and a reason,
the calls in the report; and a controller killed with -9 right after a job was queued runs
the queued job after its restart.
"""

from __future__ import annotations

import asyncio
import sys
from collections import Counter
from pathlib import Path
from typing import Any

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from asyncua import ua  # noqa: E402
from cellrun import EXAMPLES, finish, kill9, report, start_run, wait_journal  # noqa: E402
from opcua_client import (  # noqa: E402
    call,
    cell_node,
    connect,
    free_port,
    strings,
)
from wired import wired_cell_file  # noqa: E402

from cellctl.runtime.faces.opcua_users import save_user  # noqa: E402
from cellctl.runtime.sim.buscell import simulators  # noqa: E402

SPEED = 25.0
pytestmark = pytest.mark.timeout(300)
CONTRACT = {
    "Identification": {"Name", "SoftwareRevision", "CellFileDigest"},
    "MachineryItemState": {"CurrentState"}, "OperationMode": set(),
    "Shift": {"Jobs", "Position"}, "Job": {"Name", "Level", "CycleTime", "CellTime"},
    "Human": {"Task", "Status", "Progress", "Remaining"},
    "Robot": {"Task", "Status", "Progress", "Remaining"},
    "JobQuality": {"weight"},
    "Counters": {"JobsDone", "TasksDone", "MessagesAccepted", "MessagesRefused", "Faults"},
}


def _cell(tmp: Path, ports: dict[str, Any], port: int, jobs: str) -> tuple[Path, Path]:
    """The paper's cell with the shift `jobs`, [opcua] on `port`, two users."""
    src = _shift_source(tmp)
    src.write_text(src.read_text().replace('jobs = ["J2"]', f"jobs = {jobs}"))
    users = tmp / "users.toml"
    save_user(users, "mes", "operator", "s3cret-op")  # as `cellctl opcua-user` writes them
    save_user(users, "scada", "observer", "s3cret-obs")
    journal = tmp / "journal.sqlite"
    cell = wired_cell_file(tmp / "cell.toml", ports, journal, source=src)
    with cell.open("a") as f:
        f.write(f'\n[opcua]\nendpoint = "opc.tcp://127.0.0.1:{port}"\n'
                f'users_file = "{users}"\nanonymous = true\n')
    return cell, journal


def _shift_source(tmp: Path) -> Path:
    src = tmp / "source.toml"
    if not src.exists():
        src.write_text((EXAMPLES / "paper_cell.toml").read_text().replace(
            'jobs = ["J1", "J2"]', 'jobs = ["J2"]'))
    return src


def _started(recs: list[dict]) -> bool:
    return any(r["kind"] == "task_started" for r in recs)


async def _browse(cell: Any) -> dict[str, set[str]]:
    tree = {}
    for child in await cell.get_children():
        name = (await child.read_browse_name()).Name
        tree[name] = {(await g.read_browse_name()).Name for g in await child.get_children()}
    return tree


class _Changes:
    """A data-change and event handler: every notification in arrival order."""

    def __init__(self) -> None:
        self.seen: list[tuple[str, Any, Any]] = []
        self.events: list[str] = []

    def event_notification(self, event: Any) -> None:
        self.events.append(event.Message.Text)

    def datachange_notification(self, node: Any, val: Any, data: Any) -> None:
        dv = data.monitored_item.Value
        self.seen.append((node.nodeid.Identifier, val, dv.SourceTimestamp))


async def _watch_and_feed(url: str, tmp: Path, journal: Path, proc: Any) -> dict[str, Any]:
    op = await connect(url, tmp, "mes", "s3cret-op")
    obs = await connect(url, tmp, "scada", "s3cret-obs")
    out: dict[str, Any] = {}
    ocell, idx = await cell_node(op, "paper-cell")
    cell, idx = await cell_node(obs, "paper-cell")
    human = await cell.get_child([f"{idx}:Human", f"{idx}:Task"])
    robot = await cell.get_child([f"{idx}:Robot", f"{idx}:Task"])
    out["ids"] = {"human": human.nodeid.Identifier, "robot": robot.nodeid.Identifier}
    changes = _Changes()
    sub = await obs.create_subscription(10, changes)
    await sub.subscribe_data_change([human, robot], queuesize=1000)
    await sub.subscribe_events(cell, queuesize=1000)
    # the file's shift is empty: run waits for the plant's StartShift
    out["start"] = await call(op, ocell, idx, "StartShift", strings("J2", "J2"))
    while not _started(wait_journal(journal, lambda rs: True, proc=proc)):
        await asyncio.sleep(0.05)
    out["enqueue"] = await call(op, ocell, idx, "EnqueueJobs", strings("J1"))
    with pytest.raises(ua.uaerrors.UaError):  # a wrong password opens no session
        await connect(url, tmp, "mes", "wrong")
    anon = await connect(url, tmp)
    try:
        out["tree"] = await _browse(cell)
        # refused: anonymous and observer may not call; the operator's bad arguments
        acell, _ = await cell_node(anon, "paper-cell")
        for c, node in ((anon, acell), (obs, cell)):
            with pytest.raises(ua.uaerrors.BadUserAccessDenied):
                await call(c, node, idx, "EnqueueJobs", strings("J1"))
        out["bad"] = [await call(op, ocell, idx, "EnqueueJobs", strings("J9")),
                      await call(op, ocell, idx, "EnqueueJobs",
                                 ua.Variant(7, ua.VariantType.Int32)),
                      await call(op, ocell, idx, "Hold", ua.Variant("", ua.VariantType.String)),
                      await call(op, ocell, idx, "Release"),
                      await call(op, ocell, idx, "StartShift", strings("J1"))]
        jobs = await cell.get_child([f"{idx}:Shift", f"{idx}:Jobs"])
        out["jobs_node"] = await jobs.read_value()
        for _ in range(600):  # the shift runs on; the client follows it to its end
            if proc.poll() is not None:
                break
            await asyncio.sleep(0.05)
        out["changes"] = changes.seen
        out["events"] = changes.events
    finally:
        for c in (op, obs, anon):
            try:
                await c.disconnect()
            except Exception:  # noqa: BLE001 - the server is gone with the process
                pass
    return out


def _order(timeline: list[dict], agent: str) -> list[str]:
    return [e["task"] for e in sorted(timeline, key=lambda e: e["start"])
            if e["agent"] == agent and e["outcome"] != "pause"]


def _dedup(values: list[Any]) -> list[Any]:
    out = []
    for v in values:
        if v and (not out or out[-1] != v):
            out.append(v)
    return out


def test_opcua_watches_and_feeds_a_running_shift(tmp_path: Path) -> None:
    with simulators(_shift_source(tmp_path), None, SPEED, tmp_path) as ports:
        port = free_port()
        cell, journal = _cell(tmp_path, ports, port, "[]")
        url = f"opc.tcp://127.0.0.1:{port}"
        p = start_run(cell, SPEED, tmp_path / "run.log", "--json")
        try:
            got = asyncio.run(_watch_and_feed(url, tmp_path, journal, p))
        finally:
            rc, _ = finish(p)
        assert rc == 0, (tmp_path / "run.log").read_text()[-3000:]
    for folder, names in CONTRACT.items():
        assert names <= got["tree"][folder], (folder, got["tree"].get(folder))
    assert {"EnqueueJobs", "StartShift", "Hold", "Release"} <= set(got["tree"])
    # bad arguments: a status and a reason that says what is wrong
    (s1, r1), (s2, r2), (s3, r3), (s4, r4), (s5, r5) = got["bad"]
    assert s1 == "BadInvalidArgument" and "J9" in r1
    assert s2 == "BadInvalidArgument" and "String[]" in r2
    assert s3 == "BadInvalidArgument" and "reason" in r3
    assert s4 == "BadInvalidState" and "not held" in r4
    assert s5 == "BadInvalidState" and "EnqueueJobs" in r5
    assert got["start"][0] == "Good" and got["enqueue"][0] == "Good", got
    assert got["jobs_node"] == ["J2", "J2", "J1"]
    rep = report(journal)
    assert [j["job"] for j in rep["jobs"]] == ["J2", "J2", "J1"]
    assert "fault" not in rep["shift"]
    for j in rep["jobs"]:  # the queued job ran whole, every task once
        done = Counter(e["task"] for e in j["timeline"] if e["outcome"] == "done")
        assert set(done) == set(load_tasks(cell, j["job"])) and set(done.values()) == {1}
    # every change of the agents' tasks, in the journal's order
    for agent in ("human", "robot"):
        seen = [v for nid, v, _ in got["changes"] if nid == got["ids"][agent]]
        want = [t for j in rep["jobs"] for t in _order(j["timeline"], agent)]
        assert _dedup(seen) == _dedup(want), (agent, seen, want)
    # jobs done and the shift done are events of the Cell node
    done = [e for e in got["events"] if e.startswith(("job ", "shift done"))]
    assert [e.split(" (")[0] for e in done] == ["job J2 done", "job J2 done", "job J1 done",
                                                "shift done"], got["events"]
    stamps = [ts for _, _, ts in got["changes"]]
    assert stamps == sorted(stamps)  # source timestamps: the scans' wall clock, in order
    calls = [m for j in rep["jobs"] for m in j["messages"] if m["source"] == "opcua"]
    ok = [m for m in calls if m["result"] == "accepted"]
    assert [(m["user"], m["method"], m["arguments"]) for m in ok] == [
        ("mes", "StartShift", [["J2", "J2"]]), ("mes", "EnqueueJobs", [["J1"]])]
    refused = {(m["method"], m["status"]) for m in calls if m["result"] == "refused"}
    assert {("EnqueueJobs", "BadInvalidArgument"), ("Release", "BadInvalidState"),
            ("StartShift", "BadInvalidState")} <= refused


def load_tasks(cell: Path, job: str) -> tuple[str, ...]:
    from cellctl.core.cellfile import load_cell

    return load_cell(cell).jobs[job].tasks


async def _enqueue(url: str, tmp: Path) -> tuple[str, str]:
    op = await connect(url, tmp, "mes", "s3cret-op")
    try:
        cell, idx = await cell_node(op, "paper-cell")
        return await call(op, cell, idx, "EnqueueJobs", strings("J1"))
    finally:
        await op.disconnect()


def test_opcua_queued_job_survives_kill9(tmp_path: Path) -> None:
    with simulators(_shift_source(tmp_path), None, SPEED, tmp_path) as ports:
        port = free_port()
        cell, journal = _cell(tmp_path, ports, port, '["J2", "J2"]')
        url = f"opc.tcp://127.0.0.1:{port}"
        p = start_run(cell, SPEED, tmp_path / "run.log")
        try:
            wait_journal(journal, _started, proc=p)
            assert asyncio.run(_enqueue(url, tmp_path))[0] == "Good"
            wait_journal(journal, lambda rs: any(r["kind"] == "opcua_call" for r in rs))
        finally:
            kill9(p)
        rc, _ = finish(start_run(cell, SPEED, tmp_path / "run2.log"))
        assert rc == 0, (tmp_path / "run2.log").read_text()[-3000:]
    rep = report(journal)
    assert [j["job"] for j in rep["jobs"]] == ["J2", "J2", "J1"]
    assert "fault" not in rep["shift"]
    j1 = rep["jobs"][2]
    done = Counter(e["task"] for e in j1["timeline"] if e["outcome"] == "done")
    assert set(done) == set(load_tasks(cell, "J1")) and set(done.values()) == {1}


class _Alarms:
    """The AlarmConditionType events of the Cell node, in arrival order."""

    def __init__(self) -> None:
        self.got: list[Any] = []

    def event_notification(self, event: Any) -> None:
        self.got.append(event)

    def of(self, name: str) -> list[Any]:
        return [e for e in self.got if getattr(e, "ConditionName", None) == name]


def _active(e: Any) -> bool:
    return bool(getattr(e, "ActiveState/Id", None))


async def _watch_alarms(url: str, tmp: Path, proc: Any) -> dict[str, Any]:
    op = await connect(url, tmp, "mes", "s3cret-op")
    obs = await connect(url, tmp, "scada", "s3cret-obs")
    out: dict[str, Any] = {}
    try:
        cell, idx = await cell_node(obs, "paper-cell")
        alarms = _Alarms()
        sub = await obs.create_subscription(10, alarms)
        await sub.subscribe_events(cell, ua.ObjectIds.AlarmConditionType, queuesize=1000)
        ack = ua.NodeId(ua.ObjectIds.AcknowledgeableConditionType_Acknowledge)
        acked = False
        for _ in range(2400):  # the shift runs to its end; the robot's alarm comes and goes
            robot = alarms.of("RobotFault")
            if not acked and robot and any(_active(e) for e in robot) \
                    and not _active(robot[-1]):
                last = robot[-1]
                eid = ua.Variant(last.EventId, ua.VariantType.ByteString)
                with pytest.raises(ua.uaerrors.BadUserAccessDenied):  # observers may not
                    await obs.get_node(last.NodeId).call_method(ack, eid,
                                                                ua.LocalizedText("seen"))
                await op.get_node(last.NodeId).call_method(ack, eid, ua.LocalizedText("seen"))
                with pytest.raises(ua.uaerrors.BadConditionBranchAlreadyAcked):
                    await op.get_node(last.NodeId).call_method(ack, eid,
                                                               ua.LocalizedText("again"))
                acked = True
            if proc.poll() is not None:
                break
            await asyncio.sleep(0.05)
        out["acked"] = acked
        out["events"] = list(alarms.got)
    finally:
        for c in (op, obs):
            try:
                await c.disconnect()
            except Exception:  # noqa: BLE001 - the server is gone with the process
                pass
    return out


def test_opcua_faults_are_alarms(tmp_path: Path) -> None:
    """An emergency stop of the robot raises the RobotFault alarm (AlarmConditionType) with
    its reason, active and unacknowledged; its release makes it inactive; an operator's
    Acknowledge (not an observer's) acknowledges it and it is no longer retained."""
    scenario = Path(__file__).resolve().parent / "robot_faults.toml"
    src = _shift_source(tmp_path)
    src.write_text(src.read_text().replace('jobs = ["J2"]', 'jobs = ["J1", "J2"]'))
    with simulators(src, scenario, SPEED, tmp_path) as ports:
        port = free_port()
        cell, journal = _cell(tmp_path, ports, port, '["J1", "J2"]')
        url = f"opc.tcp://127.0.0.1:{port}"
        p = start_run(cell, SPEED, tmp_path / "run.log")
        try:
            got = asyncio.run(_watch_alarms(url, tmp_path, p))
        finally:
            rc, _ = finish(p)
        assert rc == 0, (tmp_path / "run.log").read_text()[-3000:]
    robot = [e for e in got["events"] if e.ConditionName == "RobotFault"]
    summary = [(_active(e), getattr(e, "AckedState/Id", None), e.Retain, e.Message.Text)
               for e in robot]
    estop = [i for i, e in enumerate(robot) if _active(e) and "emergency" in e.Message.Text]
    assert estop, summary  # raised with its reason
    first = robot[estop[0]]
    assert getattr(first, "AckedState/Id") is False and first.Retain is True
    assert first.Severity == 700 and first.SourceName == "RobotFault"
    cleared = [i for i, e in enumerate(robot) if i > estop[0] and not _active(e)]
    assert cleared, summary  # the stop released: inactive
    assert got["acked"], summary
    acks = [e for e in robot if getattr(e, "AckedState/Id") is True and not _active(e)]
    assert acks and acks[-1].Retain is False, summary  # inactive and acknowledged: gone
    assert not _active(robot[-1]), summary  # the shift ended with the robot ready
