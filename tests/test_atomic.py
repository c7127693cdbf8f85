"""The one atomic write (stripescan.atomic): names, modes, failures, the sweep."""

from __future__ import annotations

import json
import os
import stat
import threading
from pathlib import Path

import pytest

from stripescan import atomic


def _mode(path: Path) -> int:
    return stat.S_IMODE(path.stat().st_mode)


def test_bytes_text_and_json_round_trip(tmp_path: Path) -> None:
    atomic.write_bytes(tmp_path / "a.bin", b"\x00\xffab")
    atomic.write_text(tmp_path / "a.csv", "x,y\r\n1,2\r\n", newline="")
    atomic.write_json(tmp_path / "a.json", {"n": [1, 2.5, None]})
    assert (tmp_path / "a.bin").read_bytes() == b"\x00\xffab"
    assert (tmp_path / "a.csv").read_bytes() == b"x,y\r\n1,2\r\n"
    assert json.loads((tmp_path / "a.json").read_text()) == {"n": [1, 2.5, None]}
    assert (tmp_path / "a.json").read_text().endswith("}\n")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.bin", "a.csv", "a.json"]


@pytest.mark.parametrize("mask", [0o022, 0o002, 0o077])
def test_the_mode_is_a_plain_writes(tmp_path: Path, mask: int) -> None:
    """Not mkstemp's 0600: what ``open(path, "w")`` gives under the same umask."""
    old = os.umask(mask)
    try:
        (tmp_path / "plain").write_bytes(b"x")
        atomic.write_bytes(tmp_path / "new", b"x")
        (tmp_path / "over").write_bytes(b"old")
        atomic.write_bytes(tmp_path / "over", b"x")  # a replaced file gets the new mode
    finally:
        os.umask(old)
    assert _mode(tmp_path / "plain") == 0o666 & ~mask
    assert _mode(tmp_path / "new") == _mode(tmp_path / "plain")
    assert _mode(tmp_path / "over") == _mode(tmp_path / "plain")


def test_temp_names_are_new_each_call_and_recognised(tmp_path: Path) -> None:
    names = {atomic.temp_path(tmp_path / "cloud.ply").name for _ in range(100)}
    assert len(names) == 100
    for name in names:
        assert name.startswith(".cloud.ply.") and name.endswith(".tmp")
        assert len(name) == len(".cloud.ply.") + 16 + len(".tmp")
        assert atomic.is_temp_name(name)


@pytest.mark.parametrize("name", [
    ".preview.png.0123456789abcdef.tmp", ".retention.json.tmp", ".preview.png.tmp",
    ".cloud.ply.k2x_9qzt.tmp", ".frames.csv.tmp", ".a.tmp"])
def test_recognised_names(name: str) -> None:
    assert atomic.is_temp_name(name)


@pytest.mark.parametrize("name", [
    "cloud.ply", "notes.tmp", ".cloud.ply.x.tmp.keep", ".tmp", "..tmp", ".hidden"])
def test_other_names_are_not_temporaries(name: str) -> None:
    assert not atomic.is_temp_name(name)


def test_an_error_in_the_block_keeps_the_old_file_and_no_temporary(tmp_path: Path) -> None:
    target = tmp_path / "report.json"
    target.write_text("old")
    with pytest.raises(RuntimeError, match="disk"), atomic.open_atomic(target, "w") as f:
        f.write("half of the new")
        raise RuntimeError("disk full")
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["report.json"]
    with pytest.raises(TypeError):  # not serialisable: nothing is touched
        atomic.write_json(target, {"x": object()})
    assert [p.name for p in tmp_path.iterdir()] == ["report.json"]
    with pytest.raises(ValueError, match="mode"), atomic.open_atomic(target, "a"):
        pass


def test_concurrent_writers_of_one_file_never_share_a_temporary(tmp_path: Path) -> None:
    target = tmp_path / "active.json"
    payloads = [{"id": str(i) * 32, "pad": "x" * 10_000} for i in range(8)]
    errors: list[BaseException] = []

    def write(payload: dict[str, str]) -> None:
        try:
            for _ in range(20):
                atomic.write_json(target, payload)
        except BaseException as exc:  # noqa: BLE001 (collected for the assert)
            errors.append(exc)

    threads = [threading.Thread(target=write, args=(p,)) for p in payloads]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == []
    assert json.loads(target.read_text()) in payloads
    assert [p.name for p in tmp_path.iterdir()] == ["active.json"]


def test_sweep_removes_only_temporaries_down_to_its_depth(tmp_path: Path) -> None:
    deep = tmp_path / "runs" / ("a" * 32) / "frames"
    deep.mkdir(parents=True)
    made = [tmp_path / ".retention.json.0123456789abcdef.tmp",
            tmp_path / "runs" / ("a" * 32) / ".preview.png.tmp",
            tmp_path / "runs" / ("a" * 32) / atomic.temp_path("cloud.ply").name]
    kept = [tmp_path / "retention.json", tmp_path / "runs" / ("a" * 32) / "notes.tmp",
            deep / ".index.csv.tmp"]
    for path in made + kept:
        path.write_text("x")
    (tmp_path / ".link.tmp").symlink_to(tmp_path / "retention.json")
    assert sorted(atomic.sweep(tmp_path, depth=2)) == sorted(made)
    assert all(p.exists() for p in kept)
    assert (tmp_path / ".link.tmp").is_symlink()  # a link is not a file it made
    assert atomic.sweep(tmp_path / "missing") == []
