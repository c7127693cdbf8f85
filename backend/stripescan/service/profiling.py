"""The profiler tools over a run: a column's cross-section of its latest frame, and the
height map of its cloud against the part's nominal surface (docs/api.md, "Profiler").

The latest frame comes from memory (:meth:`RunPublisher.last_frame`: the running scan's,
or the last frame of the run that ended last), else from the run's kept frames.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from stripescan.control import DEFAULT_BAND_PX
from stripescan.geometry.heightmap import cell_means, height_map
from stripescan.geometry.ply import read_ply_points
from stripescan.parts import PartError
from stripescan.recording.replay import FRAMES_DIR, ReplayError, read_frame_image, read_index
from stripescan.schemas.profiler import CrossSectionPublic, GaussFitPublic, HeightMapPublic
from stripescan.service.errors import InvalidRequest
from stripescan.service.publisher import LastFrame
from stripescan.store import RunState, TransitionError
from stripescan.stripe import THETA_G
from stripescan.stripe.crosssection import SATURATION_DN, column_cross_section

if TYPE_CHECKING:
    from stripescan.service.manager import ScanManager

DEFAULT_CELL_MM = 0.5
"""Least cell of a height map, mm (a run's step widens it: no empty rows between
profiles)."""
MAX_CELLS = 300
"""Most cells along either side of a height map (a larger cell beyond)."""


def _latest(manager: ScanManager, run_id: str, status: RunState) -> tuple[str, LastFrame]:
    """The run's latest frame and where it came from (409 when there is none)."""
    kept = manager.publisher.last_frame(run_id)
    if kept is not None:
        return kept
    if status is RunState.QUEUED:
        raise TransitionError(f"scan {run_id} is queued: it has no frame yet")
    if status is RunState.RUNNING:
        raise TransitionError(f"scan {run_id} has no frame yet")
    run_dir = manager.store.run_dir(run_id)
    try:
        index = read_index(run_dir)
        if not index:
            raise ReplayError("no frame in its index")
        last = index[-1]
        image = read_frame_image(run_dir / FRAMES_DIR / last.file)
    except ReplayError:
        raise TransitionError(
            f"scan {run_id} has ended and kept no raw frames ('Keep raw frames'): only the "
            "run that ended last keeps its last frame in memory") from None
    return "recorded", LastFrame(index=last.index, image=image, asw_px=last.asw_px)


def cross_section(manager: ScanManager, run_id: str, column: int) -> CrossSectionPublic:
    """Column ``column`` of the run's latest frame, with the Gaussian fit of its stripe.

    Raises:
        NotFound: unknown run (404). TransitionError: no frame to show (409).
        InvalidRequest: the column is outside the image (422).
    """
    scan = manager.read(run_id)
    source, frame = _latest(manager, run_id, scan.status)
    rows, width = frame.image.shape
    if not 0 <= column < width:
        raise InvalidRequest("column", f"must lie in the image: 0..{width - 1}, got {column}")
    section = column_cross_section(frame.image, column, model=manager.model)
    fit = None if section.fit is None else GaussFitPublic(
        window_rows=section.fit.window_rows, peak_row=section.fit.peak_row,
        amplitude_dn=section.fit.amplitude_dn, centre_row=section.fit.centre_row,
        sigma_px=section.fit.sigma_px, background_dn=section.fit.background_dn,
        gf_width_px=section.fit.gf_width_px, bpnn_width_px=section.fit.bpnn_width_px,
        converged=section.fit.converged)
    band = scan.config.get("band_px", DEFAULT_BAND_PX)
    return CrossSectionPublic(
        scan_id=run_id, index=frame.index, source=source,  # type: ignore[arg-type]
        column=column, rows=rows, columns=width,
        intensities=section.intensities.tolist(), saturation_dn=SATURATION_DN,
        saturated_rows=section.saturated_rows, peak_dn=section.peak_dn, theta_g=THETA_G,
        frame_asw_px=frame.asw_px, band_px=(float(band[0]), float(band[1])), fit=fit)


def _grid(a: npt.NDArray[np.float64]) -> list[list[float | None]]:
    """A grid as JSON rows, NaN as null, to the micrometre."""
    r = np.round(a, 4)
    return [[float(v) if np.isfinite(v) else None for v in row] for row in r]


def heightmap(manager: ScanManager, run_id: str, cell_mm: float | None) -> HeightMapPublic:
    """The run's cloud as a height map, with the part's nominal surface and the
    deviation from it where the part is known.

    Raises:
        NotFound: unknown run or no cloud.ply (404). TransitionError: no points (409).
    """
    scan = manager.read(run_id)
    _, path = manager.file(run_id, "cloud.ply")
    points, _props = read_ply_points(path)
    if not points.shape[0]:
        raise TransitionError(f"scan {run_id} has no points (yet): no height map")
    extent = float(np.ptp(points[:, :2], axis=0).max())
    cell = cell_mm if cell_mm is not None else max(
        DEFAULT_CELL_MM, float(scan.config.get("step_mm") or 0.0))
    cell = max(cell, extent / (MAX_CELLS - 1))
    grid = height_map(points, cell_mm=cell)
    ny, nx = grid.mean.shape
    try:
        part = manager.parts.load(scan.part)
    except (PartError, FileNotFoundError):
        part = None
    nominal = deviation = None
    rmse = None
    if part is not None:
        xc, yc = grid.centres()
        nominal = part.height(xc[None, :], yc[:, None])
        dz = points[:, 2] - part.height(points[:, 0], points[:, 1])
        deviation = cell_means(points, dz, cell_mm=cell, x0_mm=grid.x0_mm, y0_mm=grid.y0_mm,
                               nx=nx, ny=ny).mean
        finite = dz[np.isfinite(dz)]
        rmse = float(np.sqrt(np.mean(finite**2))) if finite.size else None
    z = grid.mean[np.isfinite(grid.mean)]
    return HeightMapPublic(
        scan_id=run_id, part=scan.part, x0_mm=grid.x0_mm, y0_mm=grid.y0_mm, cell_mm=cell,
        nx=nx, ny=ny, points=int(points.shape[0]), z_mm=_grid(grid.mean),
        z_range_mm=(float(z.min()), float(z.max())), truth=part is not None,
        nominal_z_mm=None if nominal is None else _grid(nominal),
        deviation_mm=None if deviation is None else _grid(deviation),
        deviation_rmse_mm=rmse)
