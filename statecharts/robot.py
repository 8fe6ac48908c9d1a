"""The robot's statechart: the UR10e's task handshake as the controller drives it.

Executing has two substates (running, and paused by a protective stop); an abort the cell asked
for (aborting) is always followed by homing (T_home); a task aborted because it ran past its
timeout (overdue) and a failure become the robot's delegate message M_R and the robot waits
(failed) for the cell's decision: home, or halt when the cell faults. Why an abort is under
way is the state, not a flag a guard reads. An
emergency stop interrupts the task (it is redone after the stop clears and the robot homes).
Timeouts are scan-clock timers owned by the runner and arrive here as `timeout` events.
"""

from __future__ import annotations

from typing import Any, ClassVar

from cellctl.core.model import Agent
from cellctl.core.scheduler.execution import Message
from statecharts.base import Chart
from statecharts.commands import Notify, RobotCommand, TaskEnded, TaskStarted

HOME = "home"


class RobotChart(Chart):
    NAME: ClassVar[str] = "robot"
    INITIAL: ClassVar[str] = "off"
    STATES: ClassVar[list[Any]] = [
        "off", "idle",
        {"name": "executing", "children": ["running", "pstop"], "initial": "running"},
        "aborting", "overdue", "failed", "homing", "estop", "halted",
    ]
    TRANSITIONS: ClassVar[list[dict[str, Any]]] = [
        {"trigger": "begin", "source": "off", "dest": "idle"},
        {"trigger": "execute", "source": "idle", "dest": "executing", "after": "send_execute"},
        {"trigger": "finished", "source": "executing", "dest": "idle", "after": "report_done"},
        # an abort that came after the task's end: the robot keeps "done" (DESIGN §7.1)
        {"trigger": "finished", "source": ["aborting", "overdue"], "dest": "idle",
         "after": "report_done"},
        {"trigger": "failed", "source": "executing", "dest": "failed",
         "after": "report_failed"},
        {"trigger": "timeout", "source": "executing", "dest": "overdue", "after": "send_abort"},
        {"trigger": "abort", "source": "executing", "dest": "aborting", "after": "send_abort"},
        {"trigger": "aborted", "source": "overdue", "dest": "failed", "after": "report_timeout"},
        {"trigger": "aborted", "source": "aborting", "dest": "homing",
         "after": "aborted_then_home"},
        {"trigger": "home", "source": ["failed", "idle"], "dest": "homing",
         "after": "send_home"},
        {"trigger": "homed", "source": "homing", "dest": "idle", "after": "report_homed"},
        {"trigger": "protective_stop", "source": "executing_running",
         "dest": "executing_pstop"},
        {"trigger": "cleared", "source": "executing_pstop", "dest": "executing_running"},
        {"trigger": "emergency_stop", "source": "executing", "dest": "estop",
         "after": "report_interrupted"},
        {"trigger": "emergency_stop", "source": ["idle", "aborting", "overdue", "failed"],
         "dest": "estop"},
        {"trigger": "emergency_stop", "source": "homing", "dest": "estop",
         "after": "home_interrupted"},
        {"trigger": "cleared", "source": "estop", "dest": "homing",
         "after": ["report_cleared", "send_home"]},
        {"trigger": "halt", "source": ["off", "idle", "executing", "aborting", "overdue",
                                       "failed", "homing", "estop"], "dest": "halted"},
        {"trigger": "end", "source": "idle", "dest": "off"},
    ]

    def __init__(self) -> None:
        super().__init__()
        self.agent = Agent.ROBOT.value

    @property
    def ready(self) -> bool:
        """Free for a new command: idle, not homing, not stopped."""
        return self.is_idle()

    @property
    def moving(self) -> bool:
        """The robot's motion goes on (running a task or homing; not paused, not stopped)."""
        return self.is_executing_running() or self.is_homing()

    @property
    def safe(self) -> bool:
        """Nothing in motion and nothing to wait for: a service stop may complete."""
        return (self.is_idle() or self.is_off() or self.is_halted() or self.is_failed()
                or self.is_estop())

    def _t(self, event: Any) -> float:
        """When the world says it happened (scan time if it did not say)."""
        return float(event.kwargs.get("time", self.now))

    # callbacks ----------------------------------------------------------------------------
    def send_execute(self, event: Any) -> None:
        self.task = event.kwargs["task"]
        self.level = event.kwargs.get("level", self.level)
        self.emit(RobotCommand("execute", self.task))
        self.emit(TaskStarted(Agent.ROBOT, self.task, self.now))

    def report_done(self, event: Any) -> None:
        self.emit(TaskEnded(Agent.ROBOT, self.task or "", self._t(event), "done"))
        self.emit(Notify(Message(Agent.ROBOT, "done", self.task, self._t(event))))

    def report_failed(self, event: Any) -> None:
        fault = event.kwargs.get("fault", "failed")
        self.emit(TaskEnded(Agent.ROBOT, self.task or "", self._t(event), "failed"))
        self.emit(Notify(Message(Agent.ROBOT, "delegate", self.task, self._t(event),
                                 why=str(fault))))

    def send_abort(self, event: Any) -> None:
        self.emit(RobotCommand("abort", self.task))

    def report_timeout(self, event: Any) -> None:
        self.emit(TaskEnded(Agent.ROBOT, self.task or "", self._t(event), "aborted"))
        self.emit(Notify(Message(Agent.ROBOT, "delegate", self.task, self.now, why="timeout")))

    def aborted_then_home(self, event: Any) -> None:
        self.emit(TaskEnded(Agent.ROBOT, self.task or "", self._t(event), "aborted"))
        self.send_home(event)

    def send_home(self, event: Any) -> None:
        self.task = HOME
        self.emit(RobotCommand("home", None))
        self.emit(TaskStarted(Agent.ROBOT, HOME, self.now))

    def report_homed(self, event: Any) -> None:
        self.emit(TaskEnded(Agent.ROBOT, HOME, self._t(event), "home"))
        self.task = None

    def report_interrupted(self, event: Any) -> None:
        self.emit(TaskEnded(Agent.ROBOT, self.task or "", self._t(event), "aborted"))
        self.emit(Notify(Message(Agent.ROBOT, "interrupted", self.task, self._t(event),
                                 why="emergency stop")))

    def home_interrupted(self, event: Any) -> None:
        self.emit(TaskEnded(Agent.ROBOT, HOME, self._t(event), "home"))

    def report_cleared(self, event: Any) -> None:
        self.emit(Notify(Message(Agent.ROBOT, "cleared", None, self._t(event))))
