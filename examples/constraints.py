"""Write constraints.txt: the versions the Docker image installs.

The runtime dependencies of pyproject.toml (``[project] dependencies``, no extras)
and theirs, resolved against the installed metadata of the interpreter that runs
this (the project's venv), one ``name==version`` line each. The Dockerfile
installs with ``pip install -c constraints.txt .``; rerun this after changing the
dependencies or upgrading the venv (tests/api/test_docker.py says when it is stale).

Run: ``.venv/bin/python examples/constraints.py [--out FILE]``.
"""

from __future__ import annotations

import argparse
import importlib.metadata as metadata
import tomllib
from pathlib import Path

from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

ROOT = Path(__file__).resolve().parents[1]
HEADER = ("# The versions the Docker image installs (pip install -c constraints.txt .):\n"
          "# the runtime dependencies only, no extras. Written by examples/constraints.py.\n")


def runtime_requirements(pyproject: Path = ROOT / "pyproject.toml") -> list[str]:
    """pyproject's ``[project] dependencies``."""
    return list(tomllib.loads(pyproject.read_text())["project"]["dependencies"])


def runtime_distributions(requirements: list[str]) -> dict[str, metadata.Distribution]:
    """The installed distributions ``requirements`` pull in, theirs included (with the
    extras a requirement names, markers evaluated here), by canonical name.

    Raises:
        importlib.metadata.PackageNotFoundError: one is not installed here.
    """
    found: dict[str, metadata.Distribution] = {}
    done: set[tuple[str, frozenset[str]]] = set()
    todo = [Requirement(r) for r in requirements]
    while todo:
        req = todo.pop()
        key = (canonicalize_name(req.name), frozenset(req.extras))
        if key in done:
            continue
        done.add(key)
        dist = metadata.distribution(req.name)
        found[key[0]] = dist
        for line in dist.requires or []:
            sub = Requirement(line)
            if sub.marker is None or any(sub.marker.evaluate({"extra": e})
                                         for e in (req.extras or {""})):
                todo.append(sub)
    return found


def constraints_text(requirements: list[str]) -> str:
    """constraints.txt for ``requirements``: a header and sorted ``name==version`` lines."""
    dists = runtime_distributions(requirements)
    return HEADER + "".join(f"{name}=={dists[name].version}\n" for name in sorted(dists))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ROOT / "constraints.txt")
    args = parser.parse_args()
    text = constraints_text(runtime_requirements())
    args.out.write_text(text)
    print(f"{args.out}: {text.count('==')} pinned distributions")


if __name__ == "__main__":
    main()
