"""The keypad profile (DESIGN §7.2 "Profiles", §12 "Keypad profile"): a stock CANopen keypad
described by its EDS, driven with canopen's own PDO maps.

Its TPDO carries a key bitmask (CiA 401 "Read input 8-bit", 0x6000, 8 keys a byte; a tick
byte beside it is ignored); its RPDOs drive per-key LEDs (0x2100 red/green/blue masks, 0x2101
blink mask, 0x2102 brightness — the maker's objects this EDS describes). A press is a key's
rising edge: releases, held keys, a repeated frame and bounce (`debounce_ms`) are not presses.
The keypad has no display and no reply frame, so the LEDs say what each key may do now (lit
in `allowed`) and flash the answer to a press (`accepted`, `refused`, `no_answer`) for
`flash_ms`; a paused cell blinks them. The key map turns presses into the panel's button
frames — DONE and REASSIGN with the agents' current tasks named, DELEGATE with the task the
`next_task`/`prev_task` keys chose among the human's remaining ones — so the rest of the
driver (the desk, the answers) is the same for every profile.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import canopen

from cellctl.logs import get_logger
from drivers.panel_codec import Button, ButtonCommand, CellState, Display, Reply, ReplyResult
from drivers.panel_contract import COMMAND_OF, MESSAGE_OF, STEP_ROLES

KEYS_INDEX = 0x6000  # CiA 401 digital inputs, 8 keys per sub-index
LED_COLOURS = {(0x2100, 1): "red", (0x2100, 2): "green", (0x2100, 3): "blue",
               (0x2101, 1): "blink", (0x2102, 1): "brightness"}
DEFAULT_EDS = Path(__file__).with_name("keypad.eds")
REFRESH_S = 1.0  # the LEDs are re-sent this often (a keypad that rebooted lights up again)
log = get_logger("cellctl.drivers.panel", agent="human")


@dataclass(frozen=True)
class KeypadConfig:
    """`[panel]` of profile keypad: the EDS, the key map, the LED map, the debounce."""

    eds: Path
    keys: Mapping[str, int]  # role -> key number from 1
    allowed: str = "green"
    accepted: str = "green"
    refused: str = "red"
    no_answer: str = "blue"
    paused: str = "blink"
    flash_s: float = 0.5
    debounce_s: float = 0.05

    @classmethod
    def from_panel(cls, panel: Mapping[str, Any], base: Path | None) -> KeypadConfig:
        eds = Path(str(panel.get("eds", DEFAULT_EDS)))
        if not eds.is_absolute() and base is not None:
            eds = base / eds
        leds = dict(panel.get("leds", {}))
        return cls(eds=eds, keys={k: int(v) for k, v in dict(panel.get("keys", {})).items()},
                   allowed=leds.get("allowed", "green"), accepted=leds.get("accepted", "green"),
                   refused=leds.get("refused", "red"), no_answer=leds.get("no_answer", "blue"),
                   paused=leds.get("paused", "blink"),
                   flash_s=float(leds.get("flash_ms", 500)) / 1000.0,
                   debounce_s=float(panel.get("debounce_ms", 50)) / 1000.0)


def load_od(eds: Path, node: int) -> canopen.ObjectDictionary:
    """The device's object dictionary from its EDS/DCF (canopen's import); ValueError with
    the key path when it cannot be used."""
    try:
        return canopen.import_od(str(eds), node)
    except Exception as e:  # noqa: BLE001 - configparser, KeyError, OSError alike
        raise ValueError(f"panel.eds: cannot import {eds}: {type(e).__name__}: {e}") from e


@dataclass
class _Flash:
    colour: str
    until: float


@dataclass
class Keypad:
    """The keypad's PDO maps (from the EDS) and what its keys and LEDs mean now."""

    remote: canopen.RemoteNode
    config: KeypadConfig
    send: Callable[[int, bytes], bool]
    tpdo_id: int = 0
    key_vars: list[Any] = field(default_factory=list)
    led_vars: dict[str, tuple[Any, Any]] = field(default_factory=dict)  # what -> (map, var)
    seq: int = 0
    human: int | None = None
    robot: int | None = None
    choices: tuple[int, ...] = ()  # the human's current task and the remaining ones
    selected: int = 0
    display: Display = field(default_factory=lambda: Display(task=0))
    _mask: int = 0
    _last_press: dict[int, float] = field(default_factory=dict)
    _flashes: dict[int, _Flash] = field(default_factory=dict)
    _sent: tuple[int, ...] | None = None
    _sent_at: float = -1e9

    def __post_init__(self) -> None:
        self.remote.tpdo.read(from_od=True)
        self.remote.rpdo.read(from_od=True)
        tpdo = next((m for m in self.remote.tpdo.map.values()
                     if m.enabled and any(v.index == KEYS_INDEX for v in m.map)), None)
        if tpdo is None:
            raise ValueError(f"panel.eds: {self.config.eds}: no enabled TPDO maps the keys "
                             f"({KEYS_INDEX:#06x})")
        self.tpdo = tpdo
        self.tpdo_id = int(tpdo.cob_id)
        self.key_vars = [v for v in tpdo.map if v.index == KEYS_INDEX]
        for m in self.remote.rpdo.map.values():
            if not m.enabled:
                continue
            for v in m.map:
                what = LED_COLOURS.get((v.index, v.subindex))
                if what is not None:
                    self.led_vars[what] = (m, v)
        if not any(c in self.led_vars for c in ("red", "green", "blue")):
            raise ValueError(f"panel.eds: {self.config.eds}: no enabled RPDO maps the key "
                             "LEDs (0x2100)")
        n_keys = 8 * len(self.key_vars)
        for role, key in self.config.keys.items():
            if not 1 <= key <= n_keys:
                raise ValueError(f"panel.keys.{role}: key {key} is not on this keypad (its "
                                 f"TPDO carries keys 1-{n_keys})")
        self.role_of = {k: r for r, k in self.config.keys.items()}

    @property
    def pdo_maps(self) -> list[Any]:
        """The maps the controller uses: the keys' TPDO and the LEDs' RPDOs."""
        out = [self.tpdo]
        for m, _ in self.led_vars.values():
            if m not in out:
                out.append(m)
        return out

    # keys in --------------------------------------------------------------------------------
    def frame(self, data: bytes, now: float) -> list[Button]:
        """The key TPDO: the presses it carries (rising edges), as button frames."""
        need = (self.tpdo.length + 7) // 8
        if len(data) < need:
            raise ValueError(f"key TPDO DLC {len(data)}, shorter than its mapping's {need}")
        self.remote.network.notify(self.tpdo_id, bytes(data[:8]), now)  # canopen's map
        mask = 0
        for v in self.key_vars:
            mask |= (int(v.raw) & 0xFF) << (8 * (v.subindex - 1))
        rising, self._mask = mask & ~self._mask, mask
        out = []
        for bit in range(8 * len(self.key_vars)):
            if not rising >> bit & 1:
                continue
            key = bit + 1
            last = self._last_press.get(key)
            self._last_press[key] = now
            if last is not None and now - last < self.config.debounce_s:
                log.info("key bounce ignored", key=key)
                continue
            b = self._press(key)
            if b is not None:
                out.append(b)
        return out

    def _press(self, key: int) -> Button | None:
        role = self.role_of.get(key)
        if role is None:
            log.info("key without a role pressed", key=key)
            return None
        if role in STEP_ROLES:
            if self.choices:
                step = 1 if role == "next_task" else -1
                self.selected = (self.selected + step) % len(self.choices)
                log.info("task chosen for delegate", task=self.choices[self.selected])
            return None
        command = COMMAND_OF[role]
        if command is ButtonCommand.DONE:
            task = self.human or 0
        elif command is ButtonCommand.REASSIGN:
            task = self.robot or 0
        else:
            task = self.choices[self.selected] if self.choices else (self.human or 0)
        self.seq = (self.seq + 1) & 0xFF
        return Button(int(command), task, self.seq, key)

    # what the controller says ---------------------------------------------------------------
    def context(self, human: int | None, robot: int | None, following: Iterable[int]) -> None:
        choices = tuple(([human] if human else []) + [t for t in following if t != human])
        if choices != self.choices:
            keep = self.choices[self.selected] if self.choices else None
            self.choices = choices
            self.selected = choices.index(keep) if keep in choices and keep != human else 0
        self.human, self.robot = human, robot

    def reply(self, r: Reply, now: float) -> None:
        """The answer to a press: its key flashes (accepted, refused, no answer)."""
        role = MESSAGE_OF.get(ButtonCommand(r.command)) \
            if r.command in tuple(ButtonCommand) else None
        key = self.config.keys.get(role or "")
        if key is None:
            return
        colour = (self.config.accepted if r.result == ReplyResult.ACCEPTED
                  else self.config.no_answer if r.result == ReplyResult.NO_ANSWER
                  else self.config.refused)
        self._flashes[key] = _Flash(colour, now + self.config.flash_s)

    # LEDs out -------------------------------------------------------------------------------
    def leds(self, now: float) -> tuple[int, int, int, int]:
        """(red, green, blue, blink) masks: lit keys may be pressed now; flashes on top."""
        masks = {"red": 0, "green": 0, "blue": 0}
        blink = 0
        state = self.display.cell_state
        if state in (CellState.RUNNING, CellState.PAUSED):
            lit = []
            if self.human:
                lit += ["done", "delegate"]
            if self.robot:
                lit.append("reassign")
            if len(self.choices) > 1:
                lit += list(STEP_ROLES)
            for role in lit:
                key = self.config.keys.get(role)
                if key is not None:
                    masks[self.config.allowed] |= 1 << (key - 1)
            if state == CellState.PAUSED and self.config.paused == "blink":
                blink = masks["red"] | masks["green"] | masks["blue"]
        for key, f in list(self._flashes.items()):
            if now >= f.until:
                del self._flashes[key]
                continue
            bit = 1 << (key - 1)
            for c in masks:
                masks[c] &= ~bit
            masks[f.colour] |= bit
            blink &= ~bit
        return masks["red"], masks["green"], masks["blue"], blink

    def flush(self, now: float, force: bool = False) -> bool:
        """Send the LED RPDOs when what they show changed (or to refresh)."""
        red, green, blue, blink = self.leds(now)
        shown = (red, green, blue, blink)
        if shown == self._sent and not force and now - self._sent_at < REFRESH_S:
            return True
        values = {"red": red, "green": green, "blue": blue, "blink": blink, "brightness": 100}
        maps: list[Any] = []
        for what, (m, v) in self.led_vars.items():
            v.raw = values[what] & ((1 << v.length) - 1)
            if m not in maps:
                maps.append(m)
        ok = all(self.send(int(m.cob_id), bytes(m.data)) for m in maps)
        if ok:
            self._sent, self._sent_at = shown, now
        return ok
