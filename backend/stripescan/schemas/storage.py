"""Schemas of ``/api/storage``: disk use and the retention setting."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field

KEEP_RUNS_DESCRIPTION = ("keep the newest N ended runs, delete older ended ones (null: no "
                         "limit); queued and running runs are never deleted nor counted")
KEEP_GB_DESCRIPTION = ("delete the oldest ended runs while the runs take more than this many "
                       "GB (1e9 bytes), never the newest ended one (null: no limit)")


class RetentionUpdate(BaseModel):
    """A new retention setting (``PUT /api/storage/retention``): applied at once and after
    every run that ends, kept in ``data_dir/retention.json`` across restarts."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    keep_runs: int | None = Field(default=None, ge=1, le=1_000_000,
                                  description=KEEP_RUNS_DESCRIPTION)
    keep_gb: float | None = Field(default=None, gt=0.0, le=1_000_000.0,
                                  description=KEEP_GB_DESCRIPTION)


class RetentionPublic(BaseModel):
    keep_runs: int | None = Field(description=KEEP_RUNS_DESCRIPTION)
    keep_gb: float | None = Field(description=KEEP_GB_DESCRIPTION)


class StoragePublic(BaseModel):
    """Disk use of the workstation's data (``GET /api/storage``); bytes as ``du -s -B1``
    counts them (blocks allocated)."""

    data_dir: str = Field(description="the data directory")
    runs: int = Field(description="run folders counted")
    runs_bytes: int = Field(description="disk use of every run's folder, bytes")
    data_bytes: int = Field(description="disk use of the whole data directory (runs, "
                            "database, calibrations), bytes")
    free_bytes: int = Field(description="free space on the data directory's filesystem, bytes")
    filesystem_bytes: int = Field(description="size of that filesystem, bytes")
    retention: RetentionPublic
    deleted: list[str] = Field(default_factory=list,
                               description="runs the retention setting deleted by this request")
