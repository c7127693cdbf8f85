"""Build step of the stripescan package; the project's metadata is in pyproject.toml.

The wheel carries the repository's top-level ``frontend/``, ``models/`` and
``sample_parts/`` as package data under ``stripescan/_data/`` (where
:mod:`stripescan.resources` finds them); the repository keeps them at the top.
An editable install copies nothing: the package then finds the top-level folders.
"""

from __future__ import annotations

import shutil
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

ROOT = Path(__file__).resolve().parent
SHIPPED = ("frontend", "models", "sample_parts")
"""Top-level folders copied into the package."""
IGNORED = shutil.ignore_patterns("__pycache__", "*.pyc", ".*")


class build_py_with_data(build_py):
    """``build_py``, then the shipped folders copied to ``<build_lib>/stripescan/_data``."""

    def run(self) -> None:
        super().run()
        if self.editable_mode:
            return
        target = Path(self.build_lib) / "stripescan" / "_data"
        for name in SHIPPED:
            source = ROOT / name
            if not source.is_dir():
                raise FileNotFoundError(f"{source}: missing, the wheel must ship it")
            shutil.copytree(source, target / name, ignore=IGNORED, dirs_exist_ok=True)

    def get_outputs(self, include_bytecode: bool = True) -> list[str]:
        outputs = list(super().get_outputs(include_bytecode))
        if self.editable_mode:
            return outputs
        target = Path(self.build_lib) / "stripescan" / "_data"
        return outputs + [str(p) for p in target.rglob("*") if p.is_file()]


setup(cmdclass={"build_py": build_py_with_data})
