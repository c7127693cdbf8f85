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


INWARD = "control geometry hardware parts scan store stripe viewer"
"""What api may reach: scan and everything scan stands on."""

ALLOWED: dict[str, Allowed] = {
    # The pure core: arrays in, arrays out; stripe reads its default model's path.
    "stripe": allow("resources", "numpy"),
    "control": allow("", "numpy"),
    "geometry": allow("", "numpy scipy plyfile cv2"),
    # Parts read manifests and meshes; the devices (simulated or, later, serial) render them.
    "parts": allow("resources", "numpy cv2 trimesh"),
    "hardware": allow("geometry parts", "numpy scipy serial cv2"),
    # Side effects each in their own place.
    "store": allow("", "numpy sqlite3"),
    "viewer": allow("control geometry parts runnames", "numpy viser"),
    # The scan drives a rig and uses everything pure; training drives the simulator
    # and is the only place torch is imported.
    "scan": allow("control geometry hardware parts store stripe viewer",
                  "numpy scipy matplotlib dask distributed"),
    # Calibration from target images: the workflow around geometry's maths.
    "calibrate": allow("geometry hardware parts stripe imageio", "numpy cv2"),
    "training": allow("hardware parts scan stripe", "numpy torch"),
    # The shell.
    "api": allow(f"{INWARD} __init__ calibrate imageio runnames settings",
                 "numpy cv2 plyfile fastapi starlette pydantic websockets sqlite3 uvicorn socket "
                 "urllib"),
    "commands": allow(f"{INWARD} api calibrate imageio resources settings training",
                      "numpy cv2 pydantic uvicorn sqlite3 socket signal subprocess urllib "
                      "websockets"),
    "cli": allow("commands"),
    "__main__": allow("cli"),
    # Top-level modules under everything.
    "settings": allow("resources", "pydantic pydantic_settings"),
    "imageio": allow("imageheader", "numpy cv2"),
    "imageheader": allow(),
    "resources": allow(),
    "runnames": allow(),
    "__init__": allow("imageheader"),
}


def unit_of(rel: Path) -> str:
    """The unit a module belongs to: its package, or its own name at the top level."""
    return rel.parts[0] if len(rel.parts) > 1 else rel.stem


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
        unit = unit_of(rel)
        if unit not in allowed:
            found.append(f"{rel.as_posix()}: {unit} has no entry in ALLOWED")
            continue
        for name in sorted(set(imported(path, pkg))):
            first, _, rest = name.partition(".")
            if first == "stripescan":
                target = rest.split(".")[0] or "__init__"
                if target != unit and target not in allowed[unit].units:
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
    shell = {"api", "commands", "cli", "__main__", "training", "hardware", "store", "viewer",
             "scan"}
    for name in pure:
        assert not ALLOWED[name].units & shell, name
    assert {u for u, a in ALLOWED.items() if "viser" in a.modules} == {"viewer"}
    assert {u for u, a in ALLOWED.items() if "torch" in a.modules} == {"training"}
    assert {u for u, a in ALLOWED.items() if "api" in a.units} == {"commands"}
    assert {u for u, a in ALLOWED.items() if "training" in a.units} == {"commands"}
    assert not ALLOWED["api"].units & {"resources", "training", "commands"}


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
