"""The panel's names and numbers have one owner (drivers/panel_contract.py), checked against
DESIGN §4 and §7.2 as written there; where the import rules make a second copy necessary (the
pure core may not import the drivers), the two are pinned equal here.
"""

from __future__ import annotations

import can
import pytest

from cellctl.core.cellfile_panel import KEY_ROLES
from cellctl.core.cellfile_panel import STEP_ROLES as CORE_STEP_ROLES
from drivers.panel import PanelDriver
from drivers.panel_can import CanPanel
from drivers.panel_codec import ButtonCommand
from drivers.panel_contract import (
    COMMAND_OF,
    DEFAULT_KEYS,
    DRIVER_KEYS,
    MESSAGE_ROLES,
    STEP_ROLES,
    key_of,
    message_of,
)
from drivers.panel_events import ButtonPress
from drivers.panel_link import bus_options
from drivers.panel_local import LocalPanel
from sim_bus.panel_operator import panel_bus_options


def test_button_commands_and_their_messages_as_design_says() -> None:
    # §7.2 TPDO1 b0: 1 DONE, 2 DELEGATE, 3 REASSIGN
    assert [message_of(n) for n in (1, 2, 3)] == ["done", "delegate", "reassign"]
    assert message_of(7) == "command 7"
    assert {m: int(c) for m, c in COMMAND_OF.items()} == {"done": 1, "delegate": 2,
                                                          "reassign": 3}
    assert ButtonPress(ButtonCommand.REASSIGN, 3, 0, 3, True, 0.0).message == "reassign"


def test_key_roles_and_numbers_as_design_says() -> None:
    # §4's [panel.keys] example: done = 1, delegate = 2, reassign = 3
    assert [key_of(c) for c in ButtonCommand] == [1, 2, 3]
    assert (MESSAGE_ROLES, STEP_ROLES) == (("done", "delegate", "reassign"),
                                           ("next_task", "prev_task"))
    assert set(DEFAULT_KEYS) == set(MESSAGE_ROLES + STEP_ROLES)
    assert len(set(DEFAULT_KEYS.values())) == len(DEFAULT_KEYS)


def test_the_core_checks_the_same_roles() -> None:
    """The cell-file checker's copy (the core imports no driver) is the contract's."""
    assert (KEY_ROLES, CORE_STEP_ROLES) == (MESSAGE_ROLES, STEP_ROLES)


def test_driver_keys_never_reach_python_can() -> None:
    panel = {"node_id": 0x16, "heartbeat_timeout_ms": 800, "controller_node": 2,
             "sdo_setup": False, "profile": "keypad", "eds": "k.eds", "keys": {"done": 1},
             "leds": {}, "debounce_ms": 20, "interface": "socketcand", "host": "127.0.0.1",
             "port": 29536, "channel": "can0", "bitrate": 125000}
    assert set(panel) - {"interface", "host", "port", "channel", "bitrate"} == DRIVER_KEYS
    can_opts = {"interface": "socketcand", "host": "127.0.0.1", "port": 29536,
                "channel": "can0", "bitrate": 125000}
    assert bus_options(panel) == can_opts  # the controller's driver
    assert panel_bus_options(panel) == can_opts  # the simulated panel's own bus


class _Half(PanelDriver):
    """A back-end that fills in nothing."""


def test_the_face_called_as_before_builds_the_can_back_end() -> None:
    """`PanelDriver(factory, numbers, …)` as callers wrote it before the face was abstract
    (python-can's `can.Bus(…)` does the same), and the face alone is never a driver."""
    d = PanelDriver(lambda: can.Bus(interface="virtual", channel="face-test"), [1, 2], node=0x16)
    try:
        assert type(d) is CanPanel and d.node == 0x16 and not d.online
    finally:
        d.close()
    assert not isinstance(LocalPanel([1], lambda send: _Silent()), CanPanel)
    with pytest.raises(TypeError, match="abstract"):  # a back-end fills in every internal
        _Half([1])


class _Silent:
    def receive(self, msg: object, now: float) -> None: ...
    def step(self, now: float) -> None: ...
