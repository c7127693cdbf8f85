"""Fixtures shared by the test packages."""

from __future__ import annotations

from collections.abc import Callable, Iterator

import numpy as np
import pytest
from scipy.optimize import curve_fit
from tests.pg import MISSING, PgServer, pg_binaries, pg_server

PAPER_EXPOSURES_MS = 0.25 * 2 ** (np.arange(13) / 2)
"""0.25 .. 16 ms in steps of sqrt(2), as ``stripescan setpoint`` sweeps."""


def _gauss(x: np.ndarray, a: float, mu: float, sigma: float) -> np.ndarray:
    return a * np.exp(-((x - mu) ** 2) / (2 * sigma**2))


def paper_width_px(part_name: str, stage_mm: float, *, seed: int = 0, frames: int = 2,
                   brightest: float = 0.1) -> float:
    """The paper's favourite width (sec. 6.2), computed here without the package's stripe
    code: render the exposure sweep, take every 10th column whose maximum is at least
    70 DN (theta_g) and below 255 (unsaturated), keep the brightest ``brightest`` share
    of them by that maximum, fit each one's 31 rows around its maximum with
    ``scipy.optimize.curve_fit`` (the column's median subtracted) and return the median
    of 6 sigma, px."""
    from stripescan.parts import load_part
    from stripescan.sim import SimulatedRig

    rig = SimulatedRig(load_part(part_name), seed=seed)
    kept: list[tuple[float, np.ndarray, np.ndarray]] = []
    for t in PAPER_EXPOSURES_MS:
        for _ in range(frames):
            image = rig.capture(exposure_ms=float(t), stage_mm=stage_mm).image.astype(float)
            for c in range(0, image.shape[1], 10):
                col = image[:, c]
                r = int(np.argmax(col))
                if 70 <= col[r] < 255:
                    lo, hi = max(r - 15, 0), min(r + 16, col.size)
                    kept.append((float(col[r]), np.arange(lo, hi, dtype=float),
                                 col[lo:hi] - np.median(col)))
    peaks = np.array([p for p, _, _ in kept])
    threshold = np.quantile(peaks, 1 - brightest, method="higher")
    widths = []
    for peak, x, y in kept:
        if peak >= threshold:
            (_, _, sigma), _ = curve_fit(_gauss, x, y, p0=(peak, x[np.argmax(y)], 1.5))
            widths.append(6 * abs(sigma))
    return float(np.median(widths))


@pytest.fixture
def paper_width() -> Callable[..., float]:
    """:func:`paper_width_px`, the paper's set point computed independently."""
    return paper_width_px


@pytest.fixture(scope="session")
def pg() -> Iterator[PgServer]:
    """A real PostgreSQL server for the session (tests/pg.py), stopped at its end;
    skipped, saying why, only where the server's binaries are not installed."""
    bin_dir = pg_binaries()
    if bin_dir is None:
        pytest.skip(MISSING)
    with pg_server(bin_dir) as server:
        yield server


@pytest.fixture
def pg_url(pg: PgServer) -> Iterator[str]:
    """The URL of a new empty database on the session's server, dropped afterwards."""
    name = pg.create_database()
    try:
        yield pg.url(name)
    finally:
        pg.drop_database(name)


@pytest.fixture(params=["sqlite", "postgresql"])
def history_url(request: pytest.FixtureRequest) -> str | None:
    """Each history a store keeps: None (SQLite in the data folder), then an empty
    PostgreSQL database."""
    if request.param == "sqlite":
        return None
    return str(request.getfixturevalue("pg_url"))
