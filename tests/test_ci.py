"""The CI run leaves the checkout as it was: ``.ci/run`` runs ``make test``, then
``.ci/clean``, which fails on any change ``git status`` sees and prints it."""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
CLEAN = REPO / ".ci" / "clean"

pytestmark = pytest.mark.skipif(shutil.which("git") is None, reason="needs git")


def _git(repo: Path, *args: str) -> None:
    env = {**os.environ, "GIT_AUTHOR_NAME": "t", "GIT_AUTHOR_EMAIL": "t@t",
           "GIT_COMMITTER_NAME": "t", "GIT_COMMITTER_EMAIL": "t@t"}
    subprocess.run(["git", *args], cwd=repo, env=env, check=True, capture_output=True)


def _clean(repo: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([str(CLEAN)], cwd=repo, capture_output=True, text=True, timeout=60)


def test_clean_fails_on_each_kind_of_change_and_not_on_ignored_files(tmp_path: Path) -> None:
    repo = tmp_path / "clone"
    (repo / "docs").mkdir(parents=True)
    (repo / "docs" / "ui_scan_idle.png").write_bytes(b"old")
    (repo / ".gitignore").write_text("/test-artifacts/\n")
    _git(repo, "init", "-q")
    _git(repo, "add", "-A")
    _git(repo, "commit", "-q", "-m", "start")
    assert _clean(repo).returncode == 0

    (repo / "test-artifacts").mkdir()
    (repo / "test-artifacts" / "ui_scan_idle.png").write_bytes(b"new")
    assert _clean(repo).returncode == 0  # ignored: where the tests write

    (repo / "docs" / "ui_scan_idle.png").write_bytes(b"new")  # a tracked file rewritten
    done = _clean(repo)
    assert done.returncode == 1
    assert done.stderr.splitlines() == ["the checkout changed:", " M docs/ui_scan_idle.png"]

    _git(repo, "checkout", "--", "docs")
    (repo / "docs" / "ui_new.png").write_bytes(b"new")  # an untracked file
    done = _clean(repo)
    assert done.returncode == 1 and "?? docs/ui_new.png" in done.stderr


def test_ci_runs_the_suite_then_the_check() -> None:
    lines = [line for line in (REPO / ".ci" / "run").read_text().splitlines()
             if line and not line.startswith("#")]
    assert lines[-2:] == ["make test", ".ci/clean"]
    assert os.access(CLEAN, os.X_OK)


def test_screenshots_go_to_test_artifacts_unless_docs_are_asked_for() -> None:
    """tests/browser/test_screenshots.py writes docs/ only under ``make docs``."""
    text = (REPO / "tests" / "browser" / "test_screenshots.py").read_text()
    assert 'SHOTS = DOCS if os.environ.get("STRIPESCAN_DOCS_SCREENSHOTS") == "1"' in text
    assert 'ROOT / "test-artifacts" / "screenshots"' in text
    assert "DOCS / f" not in text
    makefile = (REPO / "Makefile").read_text()
    assert "STRIPESCAN_DOCS_SCREENSHOTS=1 $(BIN)/pytest" in makefile.split("\ndocs:")[1]
    assert "/test-artifacts/" in (REPO / ".gitignore").read_text().splitlines()
