"""The runtime install leaves torch, Dask and matplotlib to extras (pyproject.toml):
serving and scanning never import them, and a command that needs one says which
extra to install (exit 2, one line)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
OPTIONAL = ("torch", "sympy", "dask", "distributed", "matplotlib")
"""The extras' modules (sympy comes with torch)."""

BLOCKER = '''"""Make the extras' modules unimportable, as where they are not installed."""
import sys

BLOCKED = {blocked!r}


class _Blocker:
    def find_spec(self, name, path=None, target=None):
        if name.partition(".")[0] in BLOCKED:
            raise ModuleNotFoundError(f"No module named {{name!r}}", name=name)
        return None


sys.meta_path.insert(0, _Blocker())
'''


def _env(*extra_path: Path) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("STRIPESCAN_")}
    env["PYTHONPATH"] = os.pathsep.join([*(str(p) for p in extra_path), str(REPO / "backend")])
    return env


@pytest.fixture
def without_extras(tmp_path: Path) -> dict[str, str]:
    """An environment in which torch, Dask and matplotlib cannot be imported."""
    folder = tmp_path / "blocker"
    folder.mkdir()
    (folder / "sitecustomize.py").write_text(BLOCKER.format(blocked=set(OPTIONAL)))
    return _env(folder)


def _python(code: str, env: dict[str, str], cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-c", code], env=env, cwd=cwd, capture_output=True,
                          text=True, timeout=120)


def test_serving_and_scanning_import_none_of_the_extras(tmp_path: Path) -> None:
    code = ("import json, sys; import stripescan.api, stripescan.scan, stripescan.service;"
            "from stripescan import cli; cli.build_parser();"
            f"print(json.dumps(sorted(m for m in {OPTIONAL!r} if m in sys.modules)))")
    done = _python(code, _env(), tmp_path)
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout) == []
    # The check can fail: importing what does need an extra loads it.
    done = _python("import sys, stripescan.training.train; print('torch' in sys.modules)",
                   _env(), tmp_path)
    assert done.stdout.strip() == "True", done.stderr


def test_the_blocker_blocks(without_extras: dict[str, str], tmp_path: Path) -> None:
    for name in OPTIONAL:
        done = _python(f"import {name}", without_extras, tmp_path)
        assert done.returncode == 1 and "ModuleNotFoundError" in done.stderr, name
    assert _python("import numpy, fastapi", without_extras, tmp_path).returncode == 0


@pytest.mark.parametrize(("argv", "line"), [
    (["train", "--quick"],
     "stripescan train: error: training needs torch, which is not installed: "
     "pip install 'stripescan[train]'"),
    (["study", "--parts", "plate_matt_ceramic", "--runs", "Ta", "--seeds", "2"],
     "stripescan study: error: a study needs distributed, which is not installed: "
     "pip install 'stripescan[study]'"),
    (["compare", "--part", "plate_matt_ceramic"],
     "stripescan compare: error: plotting needs matplotlib, which is not installed: "
     "pip install 'stripescan[plots]' (or --no-plots)"),
])
def test_a_command_without_its_extra_says_which_to_install(
        without_extras: dict[str, str], tmp_path: Path, argv: list[str], line: str) -> None:
    out = tmp_path / "out"
    done = subprocess.run([sys.executable, "-m", "stripescan", *argv, "--out", str(out)],
                          env=without_extras, cwd=tmp_path, capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 2, done.stderr
    assert done.stderr.splitlines() == [line]
    assert done.stdout == ""
    assert not out.exists()  # nothing ran
