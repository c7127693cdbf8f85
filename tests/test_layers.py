"""Imports point inward (STYLE.md): the pure packages import no web, viewer,
database or device module, and only the viewer imports viser."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "backend" / "stripescan"
PURE = ["stripe", "control", "geometry"]
FORBIDDEN_IN_PURE = ("fastapi", "starlette", "uvicorn", "viser", "sqlite3", "torch",
                     "stripescan.hardware", "stripescan.api", "stripescan.store",
                     "stripescan.scan", "stripescan.viewer")
TORCH_ALLOWED = {"stripe/train.py", "stripe/simdata.py"}


def imports(path: Path) -> set[str]:
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
    return names


@pytest.mark.parametrize("package", PURE)
def test_pure_packages_import_no_side_effect_layers(package: str) -> None:
    for path in sorted((PKG / package).rglob("*.py")):
        rel = path.relative_to(PKG).as_posix()
        for name in imports(path):
            for bad in FORBIDDEN_IN_PURE:
                if name == bad or name.startswith(bad + "."):
                    if bad == "torch" and rel in TORCH_ALLOWED:
                        continue
                    if bad in ("stripescan.hardware", "stripescan.scan") and rel in TORCH_ALLOWED:
                        continue  # training data generation drives the simulator
                    pytest.fail(f"{rel} imports {name}")


def test_only_the_viewer_imports_viser() -> None:
    for path in sorted(PKG.rglob("*.py")):
        rel = path.relative_to(PKG).as_posix()
        if rel.startswith("viewer/"):
            continue
        assert not any(n == "viser" or n.startswith("viser.") for n in imports(path)), rel


def test_the_hot_path_does_not_import_torch() -> None:
    import subprocess
    import sys

    code = ("import sys, numpy as np; from stripescan.stripe import measure_asw, extract_centers;"
            "img = np.zeros((960, 1280), np.uint8); img[470:490] = 200; measure_asw(img);"
            "extract_centers(img); print('torch' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
