"""Acceptance 5: a wheel built from the tree, installed (not editable) into a fresh venv
and started from another directory, serves the UI, lists the parts, computes a BPNN ASW
and runs a scan to the end: with the runtime dependencies only (no extras).

The new venv gets its dependencies from the running interpreter's site-packages
(nothing is downloaded) through a ``.pth`` line naming a folder of links to the
distributions ``pip install .`` would install: pyproject's ``dependencies`` and
theirs, resolved against this interpreter's installed metadata, so torch, Dask and
matplotlib (the extras) are not there. That folder's ``.pth`` files (an editable
stripescan among them) are not processed, so the wheel's copy is the one imported,
which the test checks.
"""

from __future__ import annotations

import importlib.util
import io
import json
import os
import shutil
import signal
import subprocess
import sys
import time
import tomllib
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import cv2
import httpx
import numpy as np
import pytest
from plyfile import PlyData
from tests.api.conftest import SHORT, free_port
from tests.api.test_asw import stripe_png

from stripescan.stripe import measure_asw, read_model

REPO = Path(__file__).resolve().parents[1]
SOURCES = ("pyproject.toml", "setup.py", "MANIFEST.in", "README.md",
           "backend", "frontend", "models", "sample_parts")
"""What the build needs (a copy, so the build leaves nothing in the working tree)."""


def _run(*args: str | Path, cwd: Path) -> str:
    done = subprocess.run([str(a) for a in args], cwd=cwd, capture_output=True, text=True,
                          timeout=300, env=_clean_env())
    assert done.returncode == 0, f"{args}: {done.stdout}\n{done.stderr}"
    return done.stdout


def _clean_env() -> dict[str, str]:
    env = {k: v for k, v in os.environ.items()
           if not k.startswith("STRIPESCAN_") and k not in ("PYTHONPATH", "PYTHONHOME")}
    env["PYTHONNOUSERSITE"] = "1"
    return env


@pytest.fixture(scope="module")
def tree(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A copy of what the build reads from the repository."""
    src = tmp_path_factory.mktemp("install") / "src"
    src.mkdir()
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "*.egg-info", "build", "dist")
    for name in SOURCES:
        if (REPO / name).is_dir():
            shutil.copytree(REPO / name, src / name, ignore=ignore)
        else:
            shutil.copy2(REPO / name, src / name)
    return src


EXTRAS_MODULES = ("torch", "sympy", "dask", "distributed", "matplotlib")
"""What the extras bring, which the runtime install must do without."""


def _load_constraints() -> Any:
    """examples/constraints.py, which resolves the runtime dependencies."""
    spec = importlib.util.spec_from_file_location("constraints", REPO / "examples" /
                                                  "constraints.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


constraints = _load_constraints()


def _runtime_site(folder: Path, *, build: bool = False) -> Path:
    """A folder of links to the top-level files of pyproject's runtime dependencies
    (and, with ``build``, of its build requirements)."""
    if folder.is_dir():
        return folder
    folder.mkdir(parents=True)
    wanted = constraints.runtime_requirements()
    if build:
        pyproject = tomllib.loads((REPO / "pyproject.toml").read_text())
        wanted = [*wanted, *pyproject["build-system"]["requires"]]
    for dist in constraints.runtime_distributions(wanted).values():
        root = Path(str(dist.locate_file("")))
        for top in {Path(str(f)).parts[0] for f in dist.files or []} - {"..", "__pycache__"}:
            link = folder / top
            if (root / top).exists() and not link.exists():
                link.symlink_to(root / top)
    return folder


def _new_venv(env_dir: Path, *, build: bool = False) -> Path:
    """A venv without pip whose dependencies are the runtime ones of this interpreter's
    site-packages (with ``build``, setuptools too, to build an editable install in it);
    its python."""
    _run(sys.executable, "-m", "venv", "--without-pip", env_dir, cwd=env_dir.parent)
    python = env_dir / "bin" / "python"
    site = Path(_run(python, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])",
                     cwd=env_dir).strip())
    deps = _runtime_site(env_dir.parent / f"runtime-site{'-build' if build else ''}",
                         build=build)
    (site / "project-dependencies.pth").write_text(f"{deps}\n")
    return python


def _install(python: Path, *args: str | Path) -> None:
    _run(sys.executable, "-m", "pip", "--python", python, "install", "-q", "--no-deps",
         "--no-index", "--no-build-isolation", *args, cwd=python.parents[2])


@pytest.fixture(scope="module")
def venv(tree: Path) -> Path:
    """A fresh venv with the wheel of this tree installed, without pip or dependencies."""
    root = tree.parent
    _run(sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q",
         "-w", root / "dist", tree, cwd=root)
    (wheel,) = (root / "dist").glob("stripescan-*.whl")
    env_dir = root / "venv"
    _install(_new_venv(env_dir), wheel)
    return env_dir


PATHS = ("import stripescan; from stripescan.settings import Settings; s = Settings();"
         "print(stripescan.__file__); print(s.frontend_dir); print(s.models_dir);"
         "print(s.parts_dir)")
"""Prints where the package and its three shipped folders are."""


pytestmark = pytest.mark.slow


def test_the_installed_package_is_imported_and_ships_its_files(venv: Path,
                                                                tmp_path: Path) -> None:
    lines = _run(venv / "bin" / "python", "-c", PATHS, cwd=tmp_path).split()
    package = Path(lines[0]).parent
    assert package.is_relative_to(venv), lines[0]
    for shipped, name in zip(lines[1:], ("frontend", "models", "sample_parts"), strict=True):
        assert Path(shipped) == package / "_data" / name
        assert _files(Path(shipped)) == _files(REPO / name)


def test_an_editable_install_uses_the_top_level_folders(tree: Path, tmp_path: Path) -> None:
    python = _new_venv(tmp_path / "venv-editable", build=True)
    _install(python, "-e", tree)
    lines = _run(python, "-c", PATHS, cwd=tmp_path).split()
    assert Path(lines[0]) == tree / "backend" / "stripescan" / "__init__.py"
    assert [Path(p) for p in lines[1:]] == [tree / "frontend", tree / "models",
                                            tree / "sample_parts"]
    assert not (tree / "backend" / "stripescan" / "_data").exists()


def _files(folder: Path) -> list[str]:
    """Names in ``folder``, without the byte code an install compiles for its scripts."""
    return sorted(p.name for p in folder.iterdir() if p.name != "__pycache__")


@pytest.fixture
def server(venv: Path, tmp_path: Path) -> Iterator[str]:
    """``stripescan serve`` of the installed copy, started in an unrelated directory."""
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    port = free_port()
    env = {**_clean_env(), "STRIPESCAN_VIEWER": "false"}
    proc = subprocess.Popen(
        [str(venv / "bin" / "stripescan"), "serve", "--port", str(port),
         "--viser-port", str(free_port()), "--data-dir", str(tmp_path / "data"), "--fast",
         "--log-level", "warning"],
        cwd=elsewhere, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    url = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 60
        while True:
            assert proc.poll() is None, proc.communicate()[0]
            assert time.monotonic() < deadline, "the installed server did not answer in 60 s"
            try:
                if httpx.get(f"{url}/api/health", timeout=2).status_code == 200:
                    break
            except httpx.TransportError:
                time.sleep(0.2)
        yield url
    finally:
        proc.send_signal(signal.SIGTERM)
        try:
            out = proc.communicate(timeout=30)[0]
        except subprocess.TimeoutExpired:
            proc.kill()
            out = proc.communicate()[0]
    assert proc.returncode == 0, out


def test_the_installed_server_serves_ui_parts_and_asw(server: str) -> None:
    r = httpx.get(f"{server}/", timeout=10)
    assert r.status_code == 200
    assert r.text == (REPO / "frontend" / "index.html").read_text()

    parts = httpx.get(f"{server}/api/parts", timeout=120).json()
    assert [p["name"] for p in parts["data"]] == sorted(
        p.stem for p in (REPO / "sample_parts").glob("*.toml"))

    png = stripe_png()
    r = httpx.post(f"{server}/api/asw", files={"file": ("s.png", png, "image/png")}, timeout=30)
    assert r.status_code == 200, r.text
    image = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_GRAYSCALE)
    expected = measure_asw(image, model=read_model(REPO / "models" / "bpnn.npz"))
    assert expected.asw is not None
    assert r.json()["method"] == "bpnn"
    assert r.json()["asw_px"] == pytest.approx(expected.asw, abs=1e-4)


NO_EXTRAS = ("import importlib.util, json, sys; import stripescan.api, stripescan.scan;"
             f"print(json.dumps({{'installed': [m for m in {EXTRAS_MODULES!r} "
             "if importlib.util.find_spec(m) is not None],"
             f"'loaded': [m for m in {EXTRAS_MODULES!r} if m in sys.modules]}}))")


def test_the_runtime_install_has_none_of_the_extras(venv: Path, tmp_path: Path) -> None:
    found = json.loads(_run(venv / "bin" / "python", "-c", NO_EXTRAS, cwd=tmp_path))
    assert found == {"installed": [], "loaded": []}
    # Here, where everything is installed, the same line finds them: the check can fail.
    here = subprocess.run([sys.executable, "-c", NO_EXTRAS], capture_output=True, text=True,
                          timeout=120, cwd=tmp_path)
    assert json.loads(here.stdout)["installed"] == list(EXTRAS_MODULES), here.stderr


def test_the_installed_server_runs_a_scan_to_the_end(server: str) -> None:
    r = httpx.post(f"{server}/api/scans", json=SHORT, timeout=30)
    assert r.status_code == 202, r.text
    scan_id = r.json()["id"]
    deadline = time.monotonic() + 120
    while True:
        scan = httpx.get(f"{server}/api/scans/{scan_id}", timeout=10).json()
        if scan["status"] not in ("queued", "running"):
            break
        assert time.monotonic() < deadline, f"the scan did not end in 120 s: {scan}"
        time.sleep(0.2)
    assert scan["status"] == "finished", scan
    assert scan["points"] > 0
    r = httpx.get(f"{server}/api/scans/{scan_id}/files/cloud.ply", timeout=30)
    assert r.status_code == 200
    cloud = PlyData.read(io.BytesIO(r.content))
    assert cloud["vertex"].count == scan["points"]
    assert np.isfinite(np.stack([cloud["vertex"][a] for a in "xyz"])).all()


def test_the_runtime_install_names_the_extra_train_needs(venv: Path, tmp_path: Path) -> None:
    done = subprocess.run([str(venv / "bin" / "stripescan"), "train", "--quick", "--out",
                           str(tmp_path / "models")], cwd=tmp_path, capture_output=True,
                          text=True, timeout=120, env=_clean_env())
    assert (done.returncode, done.stderr.splitlines()) == (2, [
        "stripescan train: error: training needs torch, which is not installed: "
        "pip install 'stripescan[train]'"])
    assert not (tmp_path / "models").exists()
