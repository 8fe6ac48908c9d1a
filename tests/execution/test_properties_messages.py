"""Properties of the executed shift when the operator and the robot send messages (hypothesis).

Random cells and plans (exec_cases), plus random operator delegates and reassigns (of
any task, at any moment, implicit or named) and robot failures. Whatever Communication accepts
or refuses, the work must stay sound: each task done once by an able agent, after its
predecessors, one thing at a time per agent, for the scenario's duration; the only fault is a
robot failure on a task the human cannot do; the human's untouched tasks keep the plan's order.
"""

from __future__ import annotations

from exec_checks import cases_with_messages, check_sound_under_messages
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st


@settings(max_examples=250, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(cases_with_messages(), st.booleans())
def test_messages_keep_the_execution_sound(case, reschedule):
    cell, plan, scenario = case
    check_sound_under_messages(cell, plan, scenario, reschedule)
