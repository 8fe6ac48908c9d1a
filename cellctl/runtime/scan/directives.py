"""The cell chart's directives to the agent charts, within the scan that decided them.

What the scheduler decides — assign a task, the human's task finished for them, withdraw,
abort or home the robot, halt both — reaches the human and robot charts here, by type,
with the level they work in.
"""

from __future__ import annotations

from typing import Any

from cellctl.core.model import Agent
from cellctl.core.scheduler import execution as ex_
from statecharts.commands import Finish, Halt
from statecharts.human import HumanChart
from statecharts.robot import RobotChart


def direct(human: HumanChart, robot: RobotChart, level: int | None, a: Any) -> None:
    """Hand one directive's action to the agent chart it is for."""
    for chart in (human, robot):
        chart.level = level
    match a:
        case ex_.Assign() if a.agent is Agent.HUMAN:
            human.assign(task=a.task, level=a.level)
        case ex_.Assign():
            robot.execute(task=a.task, level=a.level)
        case Finish():
            human.level = a.level
            human.finish(task=a.task, time=a.time)
        case ex_.Withdraw():
            human.withdraw(task=a.task)
        case ex_.AbortRobot():
            robot.abort(why=a.why)
        case ex_.HomeRobot():
            robot.home()
        case Halt():
            human.halt()
            robot.halt()
