"""The panel's names and numbers that more than one side uses (DESIGN §4, §7.2): the message
each button command carries, the key roles and their default key numbers, and the `[panel]`
keys the driver reads itself. A data contract, like the DBC beside it: the driver, the
simulated panel and keypad, and the runtime's mapping take them from here, so a button's name
or a key's number has one owner.
"""

from __future__ import annotations

from drivers.panel_codec import ButtonCommand

# the message a button command carries (DESIGN §7.2 TPDO1 b0), and back
MESSAGE_OF: dict[ButtonCommand, str] = {ButtonCommand.DONE: "done",
                                         ButtonCommand.DELEGATE: "delegate",
                                         ButtonCommand.REASSIGN: "reassign"}
COMMAND_OF: dict[str, ButtonCommand] = {m: c for c, m in MESSAGE_OF.items()}

# `[panel.keys]` roles (DESIGN §4): the messages' keys, and the keys that step through the
# human's remaining tasks (profile keypad)
MESSAGE_ROLES: tuple[str, ...] = tuple(MESSAGE_OF.values())
STEP_ROLES: tuple[str, ...] = ("next_task", "prev_task")
# the key numbers (from 1) a panel built to the cellctl profile sends in TPDO1 b4, and a
# keypad's keys where `[panel.keys]` says nothing
DEFAULT_KEYS: dict[str, int] = {"done": 1, "delegate": 2, "reassign": 3, "next_task": 4,
                                "prev_task": 5}

# `[panel]` keys the driver reads itself; every other key is an option of python-can's Bus
DRIVER_KEYS: frozenset[str] = frozenset({
    "node_id", "heartbeat_timeout_ms", "controller_node", "sdo_setup", "profile", "eds",
    "keys", "leds", "debounce_ms"})


def message_of(command: int) -> str:
    """The message a button frame's command byte names ("command N" for one it does not)."""
    try:
        return MESSAGE_OF[ButtonCommand(command)]
    except ValueError:
        return f"command {command}"


def key_of(command: ButtonCommand) -> int:
    """The key number a cellctl-profile panel sends with a command (TPDO1 b4)."""
    return DEFAULT_KEYS[MESSAGE_OF[command]]
