"""Imports point inward (docs/architecture.md): an allow-list for every package.

``ALLOWED`` says, for each package and top-level module of ``stripescan``, which
other stripescan units and which guarded modules it may import: every module
outside the standard library, and the standard library's side-effect modules in
``GUARDED_STDLIB``. There are no exemptions per file: a module imports what its
package may, or the code moves. Imports inside functions count too.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import NamedTuple

PKG = Path(__file__).resolve().parents[1] / "backend" / "stripescan"
GUARDED_STDLIB = frozenset(
    {"sqlite3", "socket", "subprocess", "multiprocessing", "http", "urllib", "signal"})
"""Standard-library modules that reach outside the process (databases, network, processes)."""


class Allowed(NamedTuple):
    """What one unit may import: stripescan units, and guarded (third-party) modules."""

    units: frozenset[str]
    modules: frozenset[str]


def allow(units: str = "", modules: str = "") -> Allowed:
    return Allowed(frozenset(units.split()), frozenset(modules.split()))


ARCHITECTURE = PKG.parents[1] / "docs" / "architecture.md"
TABLE_HEADER = "| unit | owns | may import: stripescan units |"


def unit_name(cell: str) -> str:
    """``devices/`` -> devices, ``settings.py`` -> settings, ``devices/protocols.py`` ->
    devices.protocols."""
    name = cell.strip().strip("`")
    if name.endswith("/"):
        return name[:-1]
    return name.removesuffix(".py").replace("/", ".")


def read_allowed(page: Path = ARCHITECTURE) -> dict[str, Allowed]:
    """The allow-list: the package table of docs/architecture.md, one row a unit."""
    lines = page.read_text(encoding="utf-8").splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith(TABLE_HEADER))
    table: dict[str, Allowed] = {}
    for line in lines[start + 2:]:
        if not line.startswith("|"):
            break
        cells = [c.strip() for c in line.strip().strip("|").split(" | ")]
        unit, _owns, units, modules = cells
        table[unit_name(unit)] = allow(units.replace("-", ""), modules.replace("-", ""))
    return table


ALLOWED: dict[str, Allowed] = read_allowed()
EVERYWHERE = frozenset({"atomic"})
"""Units every unit may import: standard library only, under everything (the one atomic
write, which every writer of a file uses)."""


def unit_of(rel: Path, allowed: Mapping[str, Allowed] | None = None) -> str:
    """The unit a module belongs to: a module with an entry of its own
    (``devices.protocols``), else its package, or its own name at the top level."""
    if len(rel.parts) > 1 and allowed is not None:
        own = ".".join([*rel.parts[:-1], rel.stem])
        if own in allowed:
            return own
    return rel.parts[0] if len(rel.parts) > 1 else rel.stem


def target_unit(name: str, allowed: Mapping[str, Allowed]) -> str:
    """The unit an imported ``stripescan.<rest>`` belongs to."""
    parts = name.split(".")[1:]
    for n in range(len(parts), 1, -1):
        if ".".join(parts[:n]) in allowed:
            return ".".join(parts[:n])
    return parts[0] if parts and parts[0] else "__init__"


def _absolute(node: ast.ImportFrom, rel: Path) -> str:
    """The module an ``ImportFrom`` names, relative imports resolved against ``rel``."""
    if node.level == 0:
        return node.module or ""
    package = ["stripescan", *rel.parts[:-1]]  # what ``.`` means, in a module or an __init__
    base = package[: len(package) - node.level + 1]
    return ".".join([*base, *([node.module] if node.module else [])])


def imported(path: Path, pkg: Path) -> Iterator[str]:
    """Every module ``path`` imports, absolute; ``from stripescan import x`` names
    ``stripescan.x`` when x is a module or package, ``stripescan`` otherwise."""
    rel = path.relative_to(pkg)
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            yield from (alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            module = _absolute(node, rel)
            if module != "stripescan":
                yield module
                continue
            for alias in node.names:
                is_module = (pkg / alias.name).is_dir() or (pkg / f"{alias.name}.py").is_file()
                yield f"stripescan.{alias.name}" if is_module else "stripescan"


def violations(pkg: Path, allowed: Mapping[str, Allowed]) -> list[str]:
    """Each import under ``pkg`` that its unit's entry in ``allowed`` does not permit."""
    found: list[str] = []
    for path in sorted(pkg.rglob("*.py")):
        rel = path.relative_to(pkg)
        unit = unit_of(rel, allowed)
        if unit not in allowed:
            found.append(f"{rel.as_posix()}: {unit} has no entry in ALLOWED")
            continue
        for name in sorted(set(imported(path, pkg))):
            first = name.partition(".")[0]
            if first == "stripescan":
                target = target_unit(name, allowed)
                may = allowed[unit].units
                if target.split(".")[0] != unit.split(".")[0] and target not in may \
                        and target.split(".")[0] not in may and target not in EVERYWHERE:
                    found.append(f"{rel.as_posix()}: imports {name}, which {unit} may not")
            elif first in sys.stdlib_module_names and first not in GUARDED_STDLIB:
                continue
            elif first not in allowed[unit].modules:
                found.append(f"{rel.as_posix()}: imports {name}, which {unit} may not")
    return found


def test_every_import_is_allowed() -> None:
    assert violations(PKG, ALLOWED) == []


def test_the_table_holds_the_architecture() -> None:
    pure = ("stripe", "control", "geometry")
    shell = {"api", "commands", "cli", "__main__", "training", "devices", "sim", "recording",
             "store", "viewer", "scan", "experiments", "service", "schemas"}
    for name in pure:
        assert not ALLOWED[name].units & shell, name
    assert {u for u, a in ALLOWED.items() if "viser" in a.modules} == {"viewer"}
    assert {u for u, a in ALLOWED.items() if "torch" in a.modules} == {"training"}
    assert {u for u, a in ALLOWED.items() if "api" in a.units} == {"commands"}
    assert {u for u, a in ALLOWED.items() if "training" in a.units} == {"commands"}
    assert not ALLOWED["api"].units & {"resources", "training", "commands", "sim"}
    # The rooms of the outer ring: the service knows no web framework, the web adapter
    # no simulator, acquisition no offline evaluation; Dask and matplotlib only there.
    assert not ALLOWED["service"].modules & {"fastapi", "starlette", "uvicorn", "websockets"}
    assert not ALLOWED["service"].units & {"sim", "api", "viewer"}
    assert "experiments" not in ALLOWED["scan"].units
    assert {u for u, a in ALLOWED.items() if a.modules & {"dask", "distributed", "matplotlib"}} \
        == {"experiments"}
    # The simulator is built by the rig factory (devices) and by the offline tools only.
    assert {u for u, a in ALLOWED.items() if "sim" in a.units} == {
        "devices", "calibrate", "commands"}


def _write(root: Path, rel: str, text: str) -> None:
    path = root / "stripescan" / rel
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)


def test_the_checker_reports_exactly_the_forbidden_imports(tmp_path: Path) -> None:
    """A fake package tree: the checker finds its one forbidden import, and nothing else."""
    _write(tmp_path, "__init__.py", "")
    _write(tmp_path, "settings.py", "import pydantic\n")
    _write(tmp_path, "stripe/__init__.py", "from .asw import width\n")
    _write(tmp_path, "stripe/asw.py", "import json\nimport numpy as np\n"
                                      "from stripescan import settings\n"
                                      "from . import profiles\n")
    _write(tmp_path, "stripe/profiles.py", "def f():\n    from ..control import step\n")
    _write(tmp_path, "control/__init__.py", "import numpy\n")
    _write(tmp_path, "scan/__init__.py", "from stripescan.stripe import asw\nimport sqlite3\n")
    table = {
        "__init__": allow(),
        "settings": allow("", "pydantic"),
        "stripe": allow("settings control", "numpy"),
        "control": allow("", "numpy"),
        "scan": allow("stripe", "sqlite3"),
    }
    assert violations(tmp_path / "stripescan", table) == []

    _write(tmp_path, "stripe/bad.py", "import os\n\ndef g():\n    import torch.nn\n")
    assert violations(tmp_path / "stripescan", table) == [
        "stripe/bad.py: imports torch.nn, which stripe may not"]

    table["stripe"] = allow("settings", "numpy torch")  # the lazy relative import now counts
    assert violations(tmp_path / "stripescan", table) == [
        "stripe/profiles.py: imports stripescan.control, which stripe may not"]

    del table["scan"]
    assert violations(tmp_path / "stripescan", table)[0] == (
        "scan/__init__.py: scan has no entry in ALLOWED")


def test_the_hot_path_does_not_import_torch() -> None:
    code = ("import sys, numpy as np; from stripescan.stripe import measure_asw, extract_centers;"
            "img = np.zeros((960, 1280), np.uint8); img[470:490] = 200; measure_asw(img);"
            "extract_centers(img); print('torch' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
