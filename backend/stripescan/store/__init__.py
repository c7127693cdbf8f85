"""Persistence of runs: the history database (SQLite in the data folder, or a shared
PostgreSQL) and the run files under one data directory."""

from stripescan.store.calibrations import CalibrationBook, CalibrationRow
from stripescan.store.db import RUN_FILES, OtherStation, Store, StoreInUse
from stripescan.store.engine import DB_ERRORS, DB_NAME, BadDatabaseURL, db_message, shown_url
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
    "BadDatabaseURL",
    "CalibrationBook",
    "CalibrationRow",
    "DB_ERRORS",
    "DB_NAME",
    "FINAL",
    "JobBook",
    "JobRow",
    "JobRun",
    "OtherStation",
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
    "db_message",
    "is_run_id",
    "new_run_id",
    "read_csv_rows",
    "shown_url",
    "to_jsonable",
    "utc_now",
]
