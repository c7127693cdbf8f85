"""The browser tests wait on conditions, never on delays (issue 24, acceptance 6): no
``time.sleep``, ``asyncio.sleep`` or ``page.wait_for_timeout`` outside conftest's
``wait_until`` (which pauses between checks of a condition), and no script that waits on
the page's own timing (a ``setTimeout`` or an animation frame awaited in a promise)."""

from __future__ import annotations

import ast
from pathlib import Path

HERE = Path(__file__).resolve().parent
PAUSES = {"sleep", "wait_for_timeout"}
ALLOWED = {("conftest.py", "wait_until")}
"""(file, function) where a pause may stand: the one polling helper."""


def _script_waits(text: str) -> bool:
    """Whether a script waits on the page's clock rather than on its state."""
    return "setTimeout" in text or ("Promise" in text and "requestAnimationFrame" in text)


def pauses(source: str, name: str) -> list[str]:
    """Every pause in ``source`` (file ``name``) outside ALLOWED, as ``name:line what``."""
    found: list[str] = []

    def visit(node: ast.AST, func: str) -> None:
        for child in ast.iter_child_nodes(node):
            inner = child.name if isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef) else func
            if (name, inner) not in ALLOWED:
                if isinstance(child, ast.Call):
                    f = child.func
                    called = f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", "")
                    if called in PAUSES:
                        found.append(f"{name}:{child.lineno} {called}")
                if (isinstance(child, ast.Constant) and isinstance(child.value, str)
                        and _script_waits(child.value)):
                    found.append(f"{name}:{child.lineno} a script waiting on the page's clock")
            visit(child, inner)

    visit(ast.parse(source), "")
    return found


def test_the_browser_tests_pause_only_to_check_a_condition() -> None:
    found = [f for path in sorted(HERE.glob("*.py")) if path.name != Path(__file__).name
             for f in pauses(path.read_text(encoding="utf-8"), path.name)]
    assert found == []


def test_the_check_finds_each_kind_of_pause() -> None:
    source = '''
import time, asyncio
from time import sleep
def a(page):
    time.sleep(1)
    sleep(0.5)
    page.wait_for_timeout(100)
    page.wait_for_function("() => new Promise(r => requestAnimationFrame(() => r(true)))")
async def b():
    await asyncio.sleep(1)
def wait_until(page):
    page.wait_for_timeout(100)
'''
    assert pauses(source, "test_x.py") == [
        "test_x.py:5 sleep", "test_x.py:6 sleep", "test_x.py:7 wait_for_timeout",
        "test_x.py:8 a script waiting on the page's clock", "test_x.py:10 sleep",
        "test_x.py:12 wait_for_timeout"]  # wait_until is allowed in conftest.py only
    assert pauses(source, "conftest.py")[-1] == "conftest.py:10 sleep"
