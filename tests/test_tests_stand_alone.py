"""No test calls another test, and no test module imports another: what tests share lives in
helper modules (exec_cases, exec_checks, sim_json, plan_checks, …) or fixtures. Read from the
test sources with `ast` (import-linter cannot see tests/: it is not a package)."""

from __future__ import annotations

import ast
import re
from pathlib import Path

TESTS = Path(__file__).resolve().parent

# Known, left to the engineers rewriting the driver tests (issue 19): a module of helpers each.
KNOWN = {
    "fieldbus/test_panel_sim_press_again.py": {"test_panel_sim_wire"},
    "fieldbus/test_robot_recovery.py": {"tests.fieldbus.test_robot_driver"},
    "fieldbus/test_robot_wire_fidelity.py": {"tests.fieldbus.test_robot_wire_scenarios"},
    "fieldbus/test_safety_statuses.py": {"tests.fieldbus.test_sim_robot_local"},
}


def _is_test_module(name: str) -> bool:
    return re.fullmatch(r"test_\w+", name.rsplit(".", 1)[-1]) is not None


def leaks(source: str) -> list[str]:
    """Imports of test modules, modules loaded by a test's file name, and uses of a test
    function (a call, or a reference such as `mod.test_x.hypothesis.inner_test`)."""
    out: list[str] = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            out += [f"import {a.name}" for a in node.names if _is_test_module(a.name)]
        elif isinstance(node, ast.ImportFrom) and node.module and _is_test_module(node.module):
            out.append(f"from {node.module} import …")
        elif isinstance(node, ast.Call) and any(
                isinstance(a, ast.Constant) and isinstance(a.value, str)
                and _is_test_module(a.value) for a in node.args):
            out.append(ast.unparse(node))  # sibling("test_x"), import_module("…test_x")
        elif isinstance(node, ast.Name | ast.Attribute) and isinstance(node.ctx, ast.Load):
            name = node.id if isinstance(node, ast.Name) else node.attr
            if name.startswith("test_"):
                out.append(ast.unparse(node))
    return out


def test_no_test_module_imports_or_calls_another() -> None:
    found, known_seen = {}, set()
    for path in sorted(TESTS.rglob("*.py")):
        rel = path.relative_to(TESTS).as_posix()
        for x in leaks(path.read_text(encoding="utf-8")):
            hit = {(rel, k) for k in KNOWN.get(rel, ()) if f" {k} " in f" {x} "}
            known_seen |= hit
            if not hit:
                found.setdefault(rel, []).append(x)
    assert found == {}
    stale = {(f, k) for f, ks in KNOWN.items() for k in ks} - known_seen
    assert not stale, f"fixed, delete from KNOWN: {sorted(stale)}"


def test_the_check_sees_each_kind_of_leak() -> None:
    src = ("import test_cli\n"
           "from tests.fieldbus.test_robot_driver import SpyRobot\n"
           "from exec_cases import sibling\n"
           "messages = sibling('test_properties_messages')\n"
           "def test_a():\n"
           "    messages.test_b.hypothesis.inner_test(1)\n"
           "    test_c()\n")
    assert sorted(leaks(src)) == sorted([
        "import test_cli", "from tests.fieldbus.test_robot_driver import …",
        "sibling('test_properties_messages')", "messages.test_b", "test_c"])
    assert leaks("from exec_checks import check_invariants\n"
                 "def test_a():\n    check_invariants(1)\n") == []
