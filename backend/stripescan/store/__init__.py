"""Persistence of runs: SQLite metadata and the run files under one data directory."""

from stripescan.store.db import DB_NAME, RUN_FILES, Store, StoreInUse
from stripescan.store.jobs import JobBook, JobRow, JobRun
from stripescan.store.recipes import Recipe, RecipeBook
from stripescan.store.rows import (
    RunRow,
    is_run_id,
    new_run_id,
    read_csv_rows,
    to_jsonable,
    utc_now,
)
from stripescan.store.states import (
    ACTIVE,
    FINAL,
    TRANSITIONS,
    RunState,
    TransitionError,
    check_transition,
)

__all__ = [
    "ACTIVE",
    "DB_NAME",
    "FINAL",
    "JobBook",
    "JobRow",
    "JobRun",
    "RUN_FILES",
    "TRANSITIONS",
    "Recipe",
    "RecipeBook",
    "RunRow",
    "RunState",
    "Store",
    "StoreInUse",
    "TransitionError",
    "check_transition",
    "is_run_id",
    "new_run_id",
    "read_csv_rows",
    "to_jsonable",
    "utc_now",
]
