"""One atomic write in the package (issue 20): no module but stripescan/atomic.py
replaces or renames a file, makes a named temporary file, or builds a temporary name;
the folder moves that stay are listed here with why."""

from __future__ import annotations

import ast
from pathlib import Path

PKG = Path(__file__).resolve().parents[1] / "backend" / "stripescan"

FOLDER_MOVES = {
    # a finished calibration's hidden folder into place, and a deleted one to the trash
    "service/calibrations.py": 2,
    # an imported turn's hidden folder to RUN_DIR (commands' import, its own --out)
    "scan/turntable.py": 1,
    # an import's hidden working folder to runs/<id> (POST /api/imports, shutil.move)
    "service/imports.py": 1,
    # a deleted run's folder (or its heavy files) into the data directory's trash, and
    # back when the history refuses the deletion (store/trash.py: put, put_back)
    "store/trash.py": 2,
}
"""Renames of whole folders, counted per module: not temp files, so not the atomic
module's (a folder move is atomic by itself on one file system)."""

CALLS = {"replace", "rename", "move", "mkstemp", "NamedTemporaryFile"}


def renames(path: Path) -> list[int]:
    """Lines of ``os.replace``/``os.rename``/``X.rename``/``shutil.move``/``tempfile.mkstemp``
    calls, and
    of ``X.replace(y)`` with one argument (``str.replace`` takes two)."""
    found = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if not (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)):
            continue
        name = node.func.attr
        if name not in CALLS:
            continue
        owner = node.func.value
        is_os = isinstance(owner, ast.Name) and owner.id == "os"
        if name == "replace" and not is_os and (
                len(node.args) != 1 or node.keywords
                or isinstance(owner, ast.Name) and owner.id == "dataclasses"):
            continue  # str.replace(old, new), dataclasses.replace(obj, **changes)
        found.append(node.lineno)
    return found


def test_only_the_atomic_module_renames_files() -> None:
    found = {str(p.relative_to(PKG)): len(lines) for p in sorted(PKG.rglob("*.py"))
             if p.name != "atomic.py" or p.parent != PKG
             if (lines := renames(p))}
    assert found == {k: v for k, v in FOLDER_MOVES.items() if (PKG / k).exists()}


def test_the_checker_sees_each_form(tmp_path: Path) -> None:
    code = ("import os, tempfile\n"
            "os.replace(a, b)\nos.rename(a, b)\np.rename(q)\np.replace(q)\nshutil.move(a, b)\n"
            "tempfile.mkstemp()\n's'.replace('a', 'b')\ndataclasses.replace(x, y=1)\n")
    (tmp_path / "m.py").write_text(code)
    assert renames(tmp_path / "m.py") == [2, 3, 4, 5, 6, 7]
