"""No module of service/ or api/ keeps state of its own (issue 20): locks, caches and
mutable containers live on objects the app holds (``app.state``), so two apps in one
process share nothing and a test's app starts clean.

An AST scan of every module's top level: an assignment of a lock, an event, a mutable
container (dict, list, set, their comprehensions and constructors, defaultdict,
OrderedDict, deque) or a ``functools`` cache decorator on a function fails. Constants
(tuples, frozensets, strings, numbers, compiled patterns) are fine.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "backend" / "stripescan"
STATEFUL_CALLS = frozenset({
    "Lock", "RLock", "Event", "Condition", "Semaphore", "BoundedSemaphore", "Queue",
    "dict", "list", "set", "defaultdict", "OrderedDict", "deque", "Counter", "WeakValueDictionary",
    "WeakKeyDictionary", "WeakSet", "local"})
CACHES = frozenset({"lru_cache", "cache", "cached_property"})
MUTABLE_LITERALS = (ast.Dict, ast.List, ast.Set, ast.DictComp, ast.ListComp, ast.SetComp)


def _name(node: ast.expr) -> str:
    if isinstance(node, ast.Call):
        return _name(node.func)
    if isinstance(node, ast.Attribute):
        return node.attr
    if isinstance(node, ast.Name):
        return node.id
    return ""


def _offences(source: str) -> list[str]:
    """What in a module's top level keeps state: 'line: what'."""
    found = []
    for node in ast.parse(source).body:
        value = None
        if isinstance(node, (ast.Assign, ast.AnnAssign)) and "__all__" not in ast.unparse(node):
            value = node.value
        if value is not None and (isinstance(value, MUTABLE_LITERALS) or (
                isinstance(value, ast.Call) and _name(value) in STATEFUL_CALLS)):
            found.append(f"{node.lineno}: {ast.unparse(value)[:60]}")
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            found += [f"{node.lineno}: @{ast.unparse(d)} {node.name}"
                      for d in node.decorator_list if _name(d) in CACHES]
    return found


def _modules() -> list[Path]:
    return sorted(p for unit in ("service", "api") for p in (PKG / unit).rglob("*.py"))


@pytest.mark.parametrize("path", _modules(), ids=lambda p: str(p.relative_to(PKG)))
def test_no_module_level_state(path: Path) -> None:
    assert _offences(path.read_text()) == []


def test_the_scan_finds_what_it_looks_for() -> None:
    """Each kind it refuses is found (else the test above could not fail)."""
    source = "\n".join([
        "import threading, functools", "_LOCK = threading.Lock()", "_CACHE: dict[str, int] = {}",
        "ITEMS = []", "SEEN = set()", "@functools.lru_cache(maxsize=4)", "def f(): pass",
        "@cache", "def g(): pass", "NAMES = frozenset({'a'})", "PAIR = (1, 2)", "X = 'text'"])
    lines = [o.split(":")[0] for o in _offences(source)]
    assert lines == ["2", "3", "4", "5", "7", "9"]
