"""Mermaid `stateDiagram-v2` from a chart's declared STATES and TRANSITIONS.

Drawn from the same data the machine is built from, so the diagram cannot drift from the chart.
Nested states become composite states; ids join the path with underscores.

Why not transitions' own drawer (`GraphMachine(graph_engine="mermaid")`, 0.9.3 installed): it
merges the triggers between two states into one label (`timeout | abort`), styles the one
model's active state (`Class … s_active` lines, not a static chart), and has open bugs with
nested charts (pytransitions#706: edges without labels dropped; #708: unsafe ids). Ours draws
one line per transition, which `tests/execution/test_diagram_machine.py` checks against the
running machine.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any


def _names(states: Iterable[Any], prefix: str = "") -> list[str]:
    out = []
    for s in states:
        name = s if isinstance(s, str) else s["name"]
        out.append(prefix + name)
        if not isinstance(s, str) and s.get("children"):
            out += _names(s["children"], prefix + name + "_")
    return out


def _sources(src: Any, all_states: list[str]) -> list[str]:
    if src == "*":
        return [s for s in all_states if "_" not in s]
    return [src] if isinstance(src, str) else list(src)


def _label(t: dict[str, Any]) -> str:
    label = t["trigger"]
    guards = [f"[{c}]" for c in _list(t.get("conditions"))]
    guards += [f"[not {c}]" for c in _list(t.get("unless"))]
    return " ".join([label, *guards])


def _list(x: Any) -> list[str]:
    if x is None:
        return []
    return [x] if isinstance(x, str) else list(x)


def _block(states: Iterable[Any], initial: str, prefix: str, indent: str) -> list[str]:
    lines = [f"{indent}[*] --> {prefix}{initial}"]
    for s in states:
        if isinstance(s, str):
            lines.append(f'{indent}state "{s}" as {prefix}{s}')
            continue
        sid = prefix + s["name"]
        children = s.get("children")
        if not children:
            lines.append(f'{indent}state "{s["name"]}" as {sid}')
            continue
        lines.append(f"{indent}state {sid} {{")
        first = s.get("initial") or (children[0] if isinstance(children[0], str)
                                     else children[0]["name"])
        lines += _block(children, first, sid + "_", indent + "    ")
        lines.append(f"{indent}}}")
    return lines


def mermaid(states: list[Any], transitions: list[dict[str, Any]], initial: str,
            title: str | None = None) -> str:
    """The chart as Mermaid text (one transition per line, guards in brackets)."""
    lines = ["---", f"title: {title}", "---"] if title else []
    lines.append("stateDiagram-v2")
    lines += _block(states, initial, "", "    ")
    all_states = _names(states)
    for t in transitions:
        for src in _sources(t["source"], all_states):
            dest = t.get("dest") or src
            suffix = " (internal)" if t.get("dest") is None else ""
            lines.append(f"    {src} --> {dest} : {_label(t)}{suffix}")
    return "\n".join(lines) + "\n"
