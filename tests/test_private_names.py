"""A module's `_name` is its own (DESIGN §11, issue 19): no module of the project imports a
private name from another, and no test imports one from the drivers or the runtime (tests reach
them through their public faces). import-linter checks modules, not names: this is read from
the sources with `ast`. Known reaches are listed; each must still exist (once fixed, delete
it), and a new one fails."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PROJECT = ("cellctl", "statecharts", "drivers", "sim_bus")
# what a test may not take a private name from: the far-world edges and the runtime
FACED = ("drivers", "cellctl.runtime")

KNOWN = {
    "sim_bus/keypad_node.py": {"sim_bus.panel_node._NodeNetwork"},
}


def _private(name: str) -> bool:
    return name.startswith("_") and not name.startswith("__")


def private_imports(source: str, packages: tuple[str, ...]) -> set[str]:
    """`module._name` for each `from module import _name` of a module under `packages`."""
    out: set[str] = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module and any(
                node.module == p or node.module.startswith(p + ".") for p in packages):
            out |= {f"{node.module}.{a.name}" for a in node.names if _private(a.name)}
    return out


def _found() -> dict[str, set[str]]:
    found: dict[str, set[str]] = {}
    for folder, packages in [*((p, PROJECT) for p in PROJECT), ("tests", FACED)]:
        for path in sorted((ROOT / folder).rglob("*.py")):
            names = private_imports(path.read_text(encoding="utf-8"), packages)
            if names:
                found[path.relative_to(ROOT).as_posix()] = names
    return found


def test_no_private_name_crosses_a_module() -> None:
    found = _found()
    new = {f: n - KNOWN.get(f, set()) for f, n in found.items() if n - KNOWN.get(f, set())}
    assert new == {}, "a private name imported from another module: make it public or move it"
    stale = {f: k - found.get(f, set()) for f, k in KNOWN.items() if k - found.get(f, set())}
    assert stale == {}, "fixed: delete these from KNOWN"


def test_the_check_sees_a_private_import() -> None:
    src = ("from drivers.robot import _Op, RobotDriver\n"
           "from cellctl.runtime.scan.loop import ScanRunner\n"
           "from canopen import _x\n"
           "def f():\n    from cellctl.runtime.sim.buscell import _Proc as P\n")
    assert private_imports(src, FACED) == {"drivers.robot._Op",
                                           "cellctl.runtime.sim.buscell._Proc"}
