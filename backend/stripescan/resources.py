"""Where the files the package ships lie: the operator UI, the BPNN model, the sample parts.

The one module that finds them from its own location. A wheel carries them as
package data under ``stripescan/_data/`` (``setup.py`` copies the repository's
top-level ``frontend/``, ``models/`` and ``sample_parts/`` there at build time);
a source tree (an editable install, or ``PYTHONPATH=backend``) has no
``_data/`` and uses the top-level folders beside ``backend/``. These are
defaults only: the workstation takes its folders from
:class:`stripescan.settings.Settings`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

Resource = Literal["frontend", "models", "sample_parts"]

PACKAGE_DIR = Path(__file__).resolve().parent
"""The installed ``stripescan`` package."""
PACKAGE_DATA_DIR = PACKAGE_DIR / "_data"
"""Where a wheel carries the shipped folders."""
SOURCE_ROOT = PACKAGE_DIR.parents[1]
"""The repository root, when the package is imported from ``backend/``."""


def resource_dir(name: Resource) -> Path:
    """The shipped folder ``name``: the package data when installed, else the source tree's."""
    packaged = PACKAGE_DATA_DIR / name
    return packaged if packaged.is_dir() else SOURCE_ROOT / name


def frontend_dir() -> Path:
    """The operator UI (``index.html`` and its scripts)."""
    return resource_dir("frontend")


def models_dir() -> Path:
    """The trained models (``bpnn.npz`` and its model card)."""
    return resource_dir("models")


def parts_dir() -> Path:
    """The sample part manifests (``*.toml``) and their assets."""
    return resource_dir("sample_parts")
