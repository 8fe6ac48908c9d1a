"""A UR Dashboard server for the simulated robot (DESIGN §7.1): one `\\n`-terminated line per
command and reply, on its own TCP port.

The replies are the real server's (UR's Dashboard server reference for e-Series); the states
behind them are `ur_states.UrStates`'. Like a real robot the program state changes a moment
after `play`/`pause`/`stop`, not at once, so a client must poll `programState`; it knows only
the programs stored on it — here the cell's program (`[robot] program`, else `cellctl.urp`)
— answers `File not found: <path>` for any other, and stops a running program when it loads
one; `programState` names the program as it was loaded (a path or the bare name). In Local
mode (`local_mode`) it answers queries but refuses every command that acts on the robot, as
an e-Series does outside Remote Control (and the pendant plays only there). `load` lands a
moment after its reply (`programState` names the new file only then); every reply comes
`reply_delay_s` after its command and the greeting `greeting_delay_s` after the connect (cell
time). `PolyscopeVersion` names the software; before 5.4 there is no `safetystatus` (UR's
"could not understand" reply) and `safetymode` says it. One reply per command line: the rest
of an overlong line is discarded up to its newline and the line answered once.
"""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator

from cellctl.logs import get_logger
from drivers import ur_registers as ur
from sim_bus.asyncio_tasks import cancel, track
from sim_bus.ur_program import RobotProgram

log = get_logger("cellctl.sim_bus.dashboard", agent="robot")

GREETING = "Connected: Universal Robots Dashboard Server"
DEFAULT_PROGRAM = "cellctl.urp"
POLYSCOPE = "5.11.0.108249"
MAX_LINE = 1024
TOO_LONG = "could not understand: line too long"
LOCAL_REFUSED = ("Command is not allowed due to safety reasons, please switch robot to Remote "
                 "Control mode and reconnect to port 29999")
# commands that act on the robot: refused in Local mode (queries are answered)
REMOTE_ONLY = ("load", "play", "stop", "pause", "power on", "power off", "brake release",
               "unlock protective stop", "close safety popup", "restart safety", "shutdown")

_MODES = {m: m.name for m in ur.RobotMode}


class DashboardServer:
    """Answers Dashboard commands from the simulated robot program's state."""

    def __init__(self, program: RobotProgram, port: int = 29999, host: str = "127.0.0.1",
                 loaded: str = DEFAULT_PROGRAM, programs: tuple[str, ...] | None = None,
                 local_mode: bool = False, reply_delay_s: float = 0.0,
                 greeting_delay_s: float = 0.0, polyscope: str = POLYSCOPE) -> None:
        if host not in ("127.0.0.1", "localhost", "::1"):
            raise ValueError("the simulated robot binds loopback only")
        self.program = program
        self.host = host
        self.port = port
        self.loaded = loaded  # as it was loaded: a path or the bare name
        program.local_mode = local_mode  # the robot's switch: the pendant plays in Local
        self.reply_delay_s = reply_delay_s
        self.greeting_delay_s = greeting_delay_s
        self.polyscope = polyscope
        self.programs = {_program_name(p) for p in programs or (loaded,)}
        self._server: asyncio.Server | None = None
        self._writers: set[asyncio.StreamWriter] = set()
        self._tasks: set[asyncio.Task[None]] = set()

    async def start(self) -> None:
        self._server = await asyncio.start_server(self._serve, self.host, self.port)
        self.port = self._server.sockets[0].getsockname()[1]

    async def stop(self) -> None:
        if self._server is not None:
            self._server.close()
            for w in list(self._writers):
                w.close()
            await cancel(self._tasks)
            await self._server.wait_closed()
            self._server = None

    async def _serve(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        track(self._tasks)
        self._writers.add(writer)
        try:
            await self._pause(self.greeting_delay_s)
            writer.write((GREETING + "\n").encode())
            async for raw in _lines(reader):
                line = None if raw is None else raw.decode("utf-8", errors="replace").strip()
                await self._pause(self.reply_delay_s)
                reply = TOO_LONG if line is None else self.answer(line)
                writer.write((reply + "\n").encode())
                await writer.drain()
                if line == "quit":
                    break
        except (ConnectionError, OSError):
            pass
        finally:
            self._writers.discard(writer)
            writer.close()

    async def _pause(self, cell_s: float) -> None:
        if cell_s > 0:
            await asyncio.sleep(cell_s / self.program.speed)

    @property
    def local_mode(self) -> bool:
        return self.program.local_mode

    @local_mode.setter
    def local_mode(self, on: bool) -> None:
        self.program.local_mode = on

    def _pre_54(self) -> bool:
        major, _, rest = self.polyscope.partition(".")
        return (int(major), int(rest.partition(".")[0] or 0)) < (5, 4)

    def answer(self, line: str) -> str:
        """The reply to one Dashboard command line."""
        p = self.program
        p.step()
        cmd, _, arg = line.partition(" ")
        if self.local_mode and (line in REMOTE_ONLY or cmd == "load"):
            return LOCAL_REFUSED
        if line == "programState":
            return f"{p.program_state} {self.loaded}"
        if line == "safetystatus" and not self._pre_54():
            return f"Safetystatus: {p.safety_status}"
        if line == "safetymode":  # the older question; its names differ little
            return f"Safetymode: {p.safety_status}"
        if line == "PolyscopeVersion":
            return f"URSoftware {self.polyscope} (Mar 29 2021)"
        if line == "robotmode":
            return f"Robotmode: {_MODES.get(p.regs[ur.ROBOT_MODE], 'UNKNOWN')}"
        if line == "is in remote control":
            return "false" if self.local_mode else "true"
        if cmd == "load" and arg:
            return self._load(arg.strip())
        actions = {"play": p.play, "pause": p.pause, "stop": p.stop,
                   "unlock protective stop": p.unlock_protective_stop,
                   "power on": p.power_on, "brake release": p.brake_release}
        if line in actions:
            reply = actions[line]()
            log.info("dashboard", command=line, reply=reply)
            return reply
        if line == "close safety popup":
            return "closing safety popup"
        if line == "get loaded program":
            return f"Loaded program: {self.loaded}"
        if line == "quit":
            return "Disconnected"
        return f"could not understand: '{line}'"

    def _load(self, path: str) -> str:
        """A real UR loads only a stored program, and loading stops the one that plays."""
        if _program_name(path) not in self.programs:
            return f"File not found: {path}"

        def landed() -> None:
            self.loaded = path
        self.program.load(landed)
        return f"Loading program: {path}"


def _program_name(path: str) -> str:
    """`/programs/cellctl.urp` and `cellctl.urp` are the same stored program (by file name)."""
    return path.rsplit("/", 1)[-1]


async def _lines(reader: asyncio.StreamReader) -> AsyncIterator[bytes | None]:
    """The client's command lines, without the newline; None for a line over MAX_LINE, given
    once its newline has come (what follows it is the next command, not more of this one)."""
    buf = bytearray()
    overlong = False
    while chunk := await reader.read(4096):
        buf += chunk
        while (nl := buf.find(b"\n")) >= 0:
            line = bytes(buf[:nl])
            del buf[:nl + 1]
            yield None if overlong or len(line) > MAX_LINE else line
            overlong = False
        if len(buf) > MAX_LINE:
            overlong = True
            buf.clear()
