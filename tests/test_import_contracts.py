"""DESIGN §2's direction of imports, as the contracts of `.importlinter` checked by import-linter
(`lint-imports`): the tree passes them, and each kind of contract breaks on a copy of the tree
with one forbidden import added — the check can fail, and says where."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("cellctl", "statecharts", "drivers", "sim_bus")


def lint_imports(cwd: Path) -> subprocess.CompletedProcess[str]:
    """`lint-imports` of the environment running the tests, on the tree under `cwd`."""
    exe = shutil.which("lint-imports", path=str(Path(sys.executable).parent)) or shutil.which(
        "lint-imports")
    assert exe, "import-linter is not installed (the `test` extra)"
    env = {**os.environ, "PYTHONPATH": str(cwd), "COLUMNS": "250"}  # no wrapped chains
    return subprocess.run([exe, "--no-cache", "--no-logo"], cwd=cwd, env=env, text=True,
                          capture_output=True, timeout=120)


def test_the_tree_keeps_its_import_contracts() -> None:
    res = lint_imports(ROOT)
    assert res.returncode == 0, res.stdout + res.stderr
    assert " 0 broken" in res.stdout


@pytest.fixture
def tree_copy(tmp_path: Path) -> Path:
    """The project's packages (sources only) and its contract file, in a directory of its own."""
    for pkg in PACKAGES:
        shutil.copytree(ROOT / pkg, tmp_path / pkg,
                        ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    shutil.copy(ROOT / ".importlinter", tmp_path / ".importlinter")
    return tmp_path


# (file to which a line is added, the line, the contract that must break, the chain it names)
MUTATIONS = [
    ("cellctl/core/levels.py", "from cellctl.runtime.scan import clock",
     "The pure core imports nothing", "cellctl.core.levels -> cellctl.runtime.scan.clock"),
    ("cellctl/core/levels.py", "import sqlite3",
     "The pure core does no I/O", "cellctl.core.levels -> sqlite3"),
    ("statecharts/commands.py", "from drivers import robot_modbus",
     "statecharts import the core only", "statecharts.commands -> drivers.robot_modbus"),
    ("drivers/ur_registers.py", "from cellctl.core import model",
     "drivers never import the controller", "drivers.ur_registers -> cellctl.core.model"),
    ("sim_bus/ur_states.py", "from cellctl.core.scheduler import dynamic",
     "sim_bus imports only data contracts", "sim_bus.ur_states -> cellctl.core.scheduler"),
    ("sim_bus/panel_node.py", "from drivers import panel",
     "sim_bus imports only data contracts", "sim_bus.panel_node -> drivers.panel"),
    ("cellctl/runtime/scan/clock.py", "from cellctl.runtime.faces import screen",
     "The runtime's rooms", "cellctl.runtime.scan.clock -> cellctl.runtime.faces.screen"),
    ("cellctl/runtime/service/notify.py", "from cellctl.study import runner",
     "The tree is layered", "cellctl.runtime.service.notify -> cellctl.study.runner"),
]


@pytest.mark.parametrize("path, line, contract, chain", MUTATIONS,
                         ids=[m[3].split(" -> ")[0] + "->" + m[3].split(" -> ")[1]
                              for m in MUTATIONS])
def test_a_forbidden_import_breaks_its_contract(tree_copy: Path, path: str, line: str,
                                                contract: str, chain: str) -> None:
    target = tree_copy / path
    target.write_text(target.read_text(encoding="utf-8") + f"\n{line}  # the forbidden one\n",
                      encoding="utf-8")
    res = lint_imports(tree_copy)
    assert res.returncode != 0, res.stdout
    broken = res.stdout.split("Broken contracts", 1)[-1]
    assert contract in broken, res.stdout
    assert chain in broken, res.stdout


def test_a_new_package_must_be_placed_in_the_tree(tree_copy: Path) -> None:
    """The layers are exhaustive: a package nobody placed is an error, not a free pass."""
    (tree_copy / "cellctl" / "runtime" / "lobby").mkdir()
    (tree_copy / "cellctl" / "runtime" / "lobby" / "__init__.py").write_text("")
    res = lint_imports(tree_copy)
    assert res.returncode != 0
    assert "cellctl.runtime.lobby" in res.stdout + res.stderr


def test_an_exemption_for_an_import_that_is_gone_is_an_error(tree_copy: Path) -> None:
    """The known violations listed in the file must still exist: once fixed, delete them."""
    cfg = tree_copy / ".importlinter"
    cfg.write_text(cfg.read_text().replace(
        "    cellctl.runtime.scan.loop -> cellctl.runtime.service.planning",
        "    cellctl.runtime.scan.loop -> cellctl.runtime.service.planning\n"
        "    cellctl.runtime.scan.clock -> cellctl.runtime.service.journal"))
    res = lint_imports(tree_copy)
    assert res.returncode != 0
    assert "cellctl.runtime.scan.clock -> cellctl.runtime.service.journal" in (
        res.stdout + res.stderr)
