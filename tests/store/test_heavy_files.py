"""Deleting a run's heavy files: the note's bytes are counted after the locks
(``count_freed`` on the moved files), right whatever deletion comes between."""

from __future__ import annotations

import threading
from datetime import UTC, datetime
from pathlib import Path

from stripescan.store.storage import (
    DELETED_NOTE,
    count_freed,
    delete_heavy_files,
    disk_bytes,
    files_deleted,
)
from stripescan.store.trash import Trash

NOW = datetime(2026, 1, 2, 3, 4, 5, tzinfo=UTC)


def _run(data_dir: Path, run_id: str = "a" * 32) -> Path:
    run_dir = data_dir / "runs" / run_id
    (run_dir / "frames").mkdir(parents=True)
    for i in range(20):
        (run_dir / "frames" / f"{i:06d}.png").write_bytes(b"x" * 5000)
    (run_dir / "cloud.ply").write_bytes(b"p" * 9000)
    (run_dir / "report.json").write_text("{}")
    return run_dir


def _heavy(run_dir: Path) -> int:
    return sum(disk_bytes(run_dir / n) for n in ("cloud.ply", "mesh.ply", "frames"))


def test_the_bytes_are_counted_after_the_move_and_a_second_deletion_between_keeps_them(
        tmp_path: Path) -> None:
    """The first deletion's count comes after a second deletion's note: the sum is the
    files' bytes, once (the second freed nothing), and the first time stays."""
    trash, lock = Trash(tmp_path), threading.Lock()
    run_dir = _run(tmp_path)
    heavy = _heavy(run_dir)
    note, moved = delete_heavy_files(run_dir, now=NOW, trash=trash, lock=lock)
    assert note.bytes_freed == 0 and note.removed == ("cloud.ply", "frames/")
    assert len(moved) == 2 and all(p.parent == trash.root for p in moved)
    assert files_deleted(run_dir) == note  # listed as deleted before it is counted
    later = datetime(2026, 1, 2, 4, 0, tzinfo=UTC)
    second, nothing = delete_heavy_files(run_dir, now=later, trash=trash, lock=lock)
    assert nothing == [] and second.deleted_at == NOW
    counted = count_freed(run_dir, moved, lock=lock)
    assert counted is not None and counted.bytes_freed == heavy > 100_000
    assert count_freed(run_dir, nothing, lock=lock) == counted
    assert files_deleted(run_dir) == counted
    assert counted.deleted_at == NOW and counted.removed == ("cloud.ply", "frames/")
    trash.remove(*moved)
    assert list(trash.root.iterdir()) == []


def test_a_run_deleted_before_its_files_are_counted_is_not_written_back(
        tmp_path: Path) -> None:
    """The whole run's deletion (its folder into the trash) comes before the count: the
    count writes nothing and makes no folder again."""
    trash, lock = Trash(tmp_path), threading.Lock()
    run_dir = _run(tmp_path)
    _, moved = delete_heavy_files(run_dir, now=NOW, trash=trash, lock=lock)
    folder = trash.put(run_dir, name=run_dir.name)
    assert folder is not None and not run_dir.exists()
    assert count_freed(run_dir, moved, lock=lock) is None
    assert not run_dir.exists()
    assert (folder / DELETED_NOTE).is_file()
    trash.remove(*moved, folder)
    assert list(trash.root.iterdir()) == []
