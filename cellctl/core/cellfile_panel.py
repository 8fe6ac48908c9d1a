"""Checks of the panel's profile keys (DESIGN §4, §7.2, §12 "Keypad profile"): `profile`,
`eds`, `debounce_ms`, `[panel.keys]` and `[panel.leds]`, each error with its key path.

Whether the keys exist on the device is the EDS's to say; the driver checks that when it
loads the EDS (the core reads no device files).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from cellctl.core.cellfile_checker import Checker

PROFILES = ("cellctl", "keypad")
KEY_ROLES = ("done", "delegate", "reassign")  # required under profile keypad
STEP_ROLES = ("next_task", "prev_task")  # optional
COLOURS = ("red", "green", "blue")
LED_DEFAULTS = {"allowed": "green", "accepted": "green", "refused": "red",
                "no_answer": "blue", "paused": "blink", "flash_ms": 500}
PAUSED = ("blink", "off")
MAX_KEY = 64  # a key bitmask of up to 8 bytes


def check_profile(ck: Checker, t: Mapping[str, Any], base: Path | None) -> None:
    profile = ck.string(t, "profile", "panel", "cellctl", PROFILES) or "cellctl"
    ck.integer(t, "debounce_ms", "panel", 0, 1000)
    if profile != "keypad":
        for key in ("eds", "keys", "leds"):
            if key in t:
                ck.bad(f"panel.{key}", "only for profile = \"keypad\"")
        return
    eds = ck.string(t, "eds", "panel", None)
    if eds is None:
        if "eds" not in t:
            ck.bad("panel.eds", "missing: profile keypad needs the device's EDS/DCF")
    else:
        p = Path(eds)
        if not p.is_absolute() and base is not None:
            p = base / p
        if not p.is_file():
            ck.bad("panel.eds", f"no such file: {p}")
    _keys(ck, t.get("keys"))
    _leds(ck, t.get("leds", {}))


def _keys(ck: Checker, raw: Any) -> None:
    if raw is None:
        ck.bad("panel.keys", "missing: profile keypad needs the key map "
               "(done, delegate, reassign)")
        return
    keys = ck.table(raw, "panel.keys")
    ck.keys(keys, set(KEY_ROLES + STEP_ROLES), "panel.keys")
    used: dict[int, str] = {}
    for role in KEY_ROLES + STEP_ROLES:
        if role not in keys:
            if role in KEY_ROLES:
                ck.bad(f"panel.keys.{role}", "missing")
            continue
        n = ck.integer(keys, role, "panel.keys", 1, MAX_KEY)
        if n is None:
            continue
        if n in used:
            ck.bad(f"panel.keys.{role}", f"key {n} is already panel.keys.{used[n]}")
        used[n] = role
    if "prev_task" in keys and "next_task" not in keys:
        ck.bad("panel.keys.prev_task", "needs panel.keys.next_task")


def _leds(ck: Checker, raw: Any) -> None:
    leds = ck.table(raw, "panel.leds")
    ck.keys(leds, set(LED_DEFAULTS), "panel.leds")
    for role in ("allowed", "accepted", "refused", "no_answer"):
        ck.string(leds, role, "panel.leds", None, COLOURS)
    ck.string(leds, "paused", "panel.leds", None, PAUSED)
    ck.integer(leds, "flash_ms", "panel.leds", 50, 10_000)
