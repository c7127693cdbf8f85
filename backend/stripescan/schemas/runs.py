"""Schemas of a run's life beyond its configuration (issue 15): its phase, and the
picture of its last frame. Kept apart from :mod:`stripescan.schemas.scans` (at its size
limit), which re-exports :data:`RunPhase`."""

from __future__ import annotations

from typing import Literal

RunPhase = Literal["queued", "acquiring", "building_surface", "finished", "aborted", "failed",
                   "interrupted"]
"""Where a run is: its status, with running split at the end of acquisition."""

PREVIEW_FILE = "preview.png"
"""The picture of a run's last previewed frame, in its folder (GET /api/scans/{id}/preview.png)."""
PREVIEW_META_FILE = "preview.json"
"""The frame index, size and centres of :data:`PREVIEW_FILE` (GET /api/scans/{id}/preview)."""
