"""DESIGN §2's import direction for the far-world edges, read from the source with `ast`.

`sim_bus` may import only data contracts — the register map and the panel codec/DBC of
`drivers`, the core's model, cell-file and scenario loaders — so that a simulator cannot agree
with the controller by sharing its bugs; `drivers` never import the controller's internals.
(`cellctl.logs`, the logging set-up, is allowed to both: it carries no behaviour.)
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

SIM_BUS_MAY_IMPORT = {
    "drivers.ur_registers", "drivers.panel_codec", "drivers.panel_contract",
    "cellctl.core.model", "cellctl.core.cellfile", "cellctl.core.scenario", "cellctl.core.errors",
    "cellctl.logs",
}
DRIVERS_MAY_IMPORT = {"cellctl.logs"}
PROJECT = ("cellctl", "drivers", "sim_bus", "statecharts")


def project_imports(path: Path) -> set[str]:
    """The project modules a file imports (`from drivers import x` counts as drivers.x)."""
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            subs = {f"{node.module}.{a.name}" for a in node.names
                    if (ROOT / node.module.replace(".", "/") / f"{a.name}.py").exists()}
            out |= subs or {node.module}
    return {m for m in out if m.split(".")[0] in PROJECT}


def allowed(module: str, package: str, extra: set[str]) -> bool:
    return module.split(".")[0] == package or module in extra


@pytest.mark.parametrize("path", sorted((ROOT / "sim_bus").glob("*.py")), ids=lambda p: p.name)
def test_sim_bus_imports_only_contracts(path: Path) -> None:
    bad = {m for m in project_imports(path) if not allowed(m, "sim_bus", SIM_BUS_MAY_IMPORT)}
    assert not bad, f"{path.name} imports {sorted(bad)}"


@pytest.mark.parametrize("path", sorted((ROOT / "drivers").glob("*.py")), ids=lambda p: p.name)
def test_drivers_never_import_the_controller(path: Path) -> None:
    bad = {m for m in project_imports(path) if not allowed(m, "drivers", DRIVERS_MAY_IMPORT)}
    assert not bad, f"{path.name} imports {sorted(bad)}"


def test_the_check_sees_imports() -> None:
    mods = project_imports(ROOT / "sim_bus" / "ur_program.py")
    assert {"drivers.ur_registers", "cellctl.core.model"} <= mods
