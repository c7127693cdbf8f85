"""The layout holds: docs/architecture.md's package table is the package's folders and
top-level modules, no module is over 500 lines, no function of the outer ring's
acquisition, service and API is over 60, and ruff's complexity rules stay on."""

from __future__ import annotations

import ast
import tomllib
from pathlib import Path

from tests.test_layers import ALLOWED, PKG

REPO = PKG.parents[1]
MAX_MODULE_LINES = 500
MAX_FUNCTION_LINES = 60
SHORT_FUNCTION_UNITS = ("scan", "service", "api")


def package_units(pkg: Path = PKG) -> set[str]:
    """Every folder with an __init__ and every top-level module of the package."""
    units = {p.parent.name for p in pkg.glob("*/__init__.py")}
    units |= {p.stem for p in pkg.glob("*.py")}
    return units


def test_the_architecture_table_is_the_tree() -> None:
    documented = {u for u in ALLOWED if "." not in u}
    assert documented == package_units()
    for sub in (u for u in ALLOWED if "." in u):  # a module with a row of its own
        assert (PKG / (sub.replace(".", "/") + ".py")).is_file(), sub


def test_a_new_folder_breaks_the_table(tmp_path: Path) -> None:
    (tmp_path / "newroom").mkdir()
    (tmp_path / "newroom" / "__init__.py").write_text("")
    (tmp_path / "settings.py").write_text("")
    assert package_units(tmp_path) == {"newroom", "settings"}
    assert "newroom" not in ALLOWED


def _long_functions(path: Path, root: Path = PKG) -> list[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    return [f"{path.relative_to(root)}:{node.lineno} {node.name} "
            f"({node.end_lineno - node.lineno + 1} lines)"  # type: ignore[operator]
            for node in ast.walk(tree)
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef)
            and node.end_lineno - node.lineno + 1 > MAX_FUNCTION_LINES]  # type: ignore[operator]


def test_no_module_over_500_lines() -> None:
    long = {str(p.relative_to(PKG)): n for p in PKG.rglob("*.py")
            if (n := len(p.read_text(encoding="utf-8").splitlines())) > MAX_MODULE_LINES}
    assert long == {}


def test_no_function_over_60_lines_in_scan_service_api() -> None:
    found = [f for unit in SHORT_FUNCTION_UNITS for p in sorted((PKG / unit).rglob("*.py"))
             for f in _long_functions(p)]
    assert found == []


def test_the_checker_finds_a_long_function(tmp_path: Path) -> None:
    body = "\n".join(f"    x{i} = {i}" for i in range(MAX_FUNCTION_LINES - 1))
    short = tmp_path / "short.py"
    short.write_text(f"def f():\n{body}\n")  # 60 lines with its def
    long = tmp_path / "long.py"
    method = "\n".join(f"        x{i} = {i}" for i in range(MAX_FUNCTION_LINES - 1))
    long.write_text(f"class C:\n    def g(self):\n{method}\n        return 1\n")
    assert _long_functions(short, tmp_path) == []
    assert _long_functions(long, tmp_path) == ["long.py:2 g (61 lines)"]


def test_ruff_complexity_rules_stay_on() -> None:
    config = tomllib.loads((REPO / "pyproject.toml").read_text(encoding="utf-8"))
    lint = config["tool"]["ruff"]["lint"]
    assert {"C90", "PLR0915"} <= set(lint["select"])
    assert lint["mccabe"]["max-complexity"] <= 12
    ignored = {rule for rules in lint.get("per-file-ignores", {}).values() for rule in rules}
    exempt = {glob for glob, rules in lint.get("per-file-ignores", {}).items()
              if {"C90", "PLR0915"} & set(rules)}
    assert not any(glob.startswith("backend") for glob in exempt), ignored


def test_every_unit_imports_first_in_a_fresh_interpreter() -> None:
    """No import circle bites whichever room a program imports first (the simulator
    imports the devices' protocols, whose package holds the factory that builds it)."""
    import subprocess
    import sys

    units = sorted(u for u in ALLOWED if u not in ("__main__",))
    failed = {}
    for unit in units:
        done = subprocess.run([sys.executable, "-c", f"import stripescan.{unit}"],
                              capture_output=True, text=True, timeout=120)
        if done.returncode != 0:
            failed[unit] = done.stderr.strip().splitlines()[-1]
    assert failed == {}
