"""What the store at fac32bf reads from tests/data/history_v0/stripescan.db, as JSON."""
import dataclasses
import json
import shutil
import sys
import tempfile
from pathlib import Path

from stripescan.store import Store


def plain(obj):
    d = dataclasses.asdict(obj)
    return {k: (v.isoformat() if hasattr(v, "isoformat") else v) for k, v in d.items()}

with tempfile.TemporaryDirectory() as tmp:
    shutil.copy(sys.argv[1], Path(tmp) / "stripescan.db")
    store = Store(Path(tmp))
    runs, total = store.list_runs(limit=1000)
    out = {"runs": [plain(r) for r in runs], "recipes": [plain(r) for r in store.recipes.list()],
           "jobs": [plain(j) for j in store.jobs.list_jobs()],
           "job_runs": [plain(r) for j in store.jobs.list_jobs() for r in store.jobs.runs(j.id)],
           "verdicts": [list(v) for v in store.jobs.verdicts()]}
    store.close()
print(json.dumps(out, indent=1, sort_keys=True, ensure_ascii=False))
