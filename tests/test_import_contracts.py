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


PROBE = "forbidden_probe"  # a module added to a package of the copy, holding one import

# (package that gets the probe, its import, the contract that must break, the chain it names)
MUTATIONS = [
    ("cellctl/core", "import cellctl.runtime.scan", "The pure core imports nothing",
     "cellctl.core.forbidden_probe -> cellctl.runtime.scan"),
    ("cellctl/core", "import sqlite3", "The pure core does no I/O",
     "cellctl.core.forbidden_probe -> sqlite3"),
    ("statecharts", "import drivers", "statecharts import the core only",
     "statecharts.forbidden_probe -> drivers"),
    ("drivers", "import cellctl.core", "drivers never import the controller",
     "drivers.forbidden_probe -> cellctl.core"),
    ("sim_bus", "import cellctl.core.scheduler", "sim_bus imports only data contracts",
     "sim_bus.forbidden_probe -> cellctl.core.scheduler"),
    ("sim_bus", "import statecharts", "sim_bus imports only data contracts",
     "sim_bus.forbidden_probe -> statecharts"),
    ("cellctl/runtime/scan", "import cellctl.runtime.faces", "The runtime's rooms",
     "cellctl.runtime.scan.forbidden_probe -> cellctl.runtime.faces"),
    ("cellctl/runtime/ports", "import cellctl.runtime.service", "The runtime's rooms",
     "cellctl.runtime.ports.forbidden_probe -> cellctl.runtime.service"),
    ("cellctl/runtime/service", "import cellctl.study", "The tree is layered",
     "cellctl.runtime.service.forbidden_probe -> cellctl.study"),
]


def _probe(tree: Path, package: str, line: str) -> None:
    (tree / package / f"{PROBE}.py").write_text(f"{line}  # the forbidden one\n")


def _broken(res: subprocess.CompletedProcess[str]) -> str:
    assert res.returncode != 0, res.stdout
    return res.stdout.split("Broken contracts", 1)[-1]


@pytest.mark.parametrize("package, line, contract, chain", MUTATIONS,
                         ids=[m[3].replace(" ", "") for m in MUTATIONS])
def test_a_forbidden_import_breaks_its_contract(tree_copy: Path, package: str, line: str,
                                                contract: str, chain: str) -> None:
    _probe(tree_copy, package, line)
    broken = _broken(lint_imports(tree_copy))
    assert contract in broken and chain in broken, broken


def test_sim_bus_may_not_use_a_drivers_client_logic(tree_copy: Path) -> None:
    """Any module of drivers but the register map and the panel codec is client logic."""
    logic = sorted(p.stem for p in (tree_copy / "drivers").glob("*.py")
                   if p.stem not in ("__init__", "ur_registers", "panel_codec"))
    assert logic
    _probe(tree_copy, "sim_bus", f"import drivers.{logic[0]}")
    broken = _broken(lint_imports(tree_copy))
    assert f"sim_bus.{PROBE} -> drivers.{logic[0]}" in broken, broken


def test_a_new_package_must_be_placed_in_the_tree(tree_copy: Path) -> None:
    """The layers are exhaustive: a package nobody placed is an error, not a free pass."""
    (tree_copy / "cellctl" / "runtime" / "lobby").mkdir()
    (tree_copy / "cellctl" / "runtime" / "lobby" / "__init__.py").write_text("")
    res = lint_imports(tree_copy)
    assert res.returncode != 0
    assert "cellctl.runtime.lobby" in res.stdout + res.stderr


def test_an_exemption_for_an_import_that_is_gone_is_an_error(tree_copy: Path) -> None:
    """Known violations are listed as ignored imports; one that matches no import fails the
    check (it was fixed: delete it)."""
    cfg = tree_copy / ".importlinter"
    cfg.write_text(cfg.read_text() + "\n[importlinter:contract:probe]\nname = probe\n"
                   "type = forbidden\nsource_modules = cellctl.core\n"
                   "forbidden_modules = cellctl.runtime\n"
                   "ignored_imports = cellctl.core -> cellctl.runtime\n")
    res = lint_imports(tree_copy)
    assert res.returncode != 0
    assert "No matches for ignored import cellctl.core -> cellctl.runtime" in res.stdout
