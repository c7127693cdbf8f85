"""Fixtures for the calibration tests: the real Ciclop images and a synthetic rig.

The synthetic rig renders a chessboard through a known pinhole camera (ray per
pixel onto the board plane, 2 x 2 supersampled), and a laser plane as a Gaussian
line on the board, so a calibration from its images is checked against the truth.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest

REAL = Path(__file__).resolve().parents[1] / "data" / "real_calibration"
COLUMNS, ROWS, SQUARE_MM = 9, 6, 10.0
WIDTH, HEIGHT = 800, 600
K_TRUE = np.array([[900.0, 0.0, 401.5], [0.0, 905.0, 298.0], [0.0, 0.0, 1.0]])
LASER_N = np.array([1.0, 0.0, -0.25]) / np.linalg.norm([1.0, 0.0, -0.25])
LASER_D = float(LASER_N @ np.array([5.0, 0.0, 210.0]))  # through (5, 0, 210) mm
VELOCITY = np.array([0.0, 0.8, 0.6])  # a stage point moves this way per stage mm


def rotation(rx_deg: float, ry_deg: float, rz_deg: float = 0.0) -> np.ndarray:
    """(3, 3) board -> camera rotation: the board faces the camera, then is tilted."""
    R, _ = cv2.Rodrigues(np.radians([rx_deg, ry_deg, rz_deg]))
    return np.asarray(R)


def pose(R: np.ndarray, centre_c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(R, t) that put the board's centre at ``centre_c`` (camera frame, mm)."""
    middle = np.array([(COLUMNS - 1) * SQUARE_MM / 2, (ROWS - 1) * SQUARE_MM / 2, 0.0])
    return R, np.asarray(centre_c, float) - R @ middle


def render(R: np.ndarray, t: np.ndarray, *, laser: bool, seed: int) -> np.ndarray:
    """(HEIGHT, WIDTH) uint8 image of the board at pose (R, t), laser on or off."""
    ss = 2
    v, u = np.mgrid[0:HEIGHT * ss, 0:WIDTH * ss]
    uu, vv = (u + 0.5) / ss - 0.5, (v + 0.5) / ss - 0.5
    rays = np.stack([(uu - K_TRUE[0, 2]) / K_TRUE[0, 0], (vv - K_TRUE[1, 2]) / K_TRUE[1, 1],
                     np.ones_like(uu)], axis=-1)
    n = R[:, 2]
    s = (n @ t) / (rays @ n)
    X = rays * s[..., None]
    b = (X - t) @ R  # board coordinates, mm
    bx, by = b[..., 0], b[..., 1]
    squares = (bx >= -SQUARE_MM) & (bx < COLUMNS * SQUARE_MM) & (by >= -SQUARE_MM) & (
        by < ROWS * SQUARE_MM)
    paper = (bx >= -2 * SQUARE_MM) & (bx < (COLUMNS + 1) * SQUARE_MM) & (
        by >= -2 * SQUARE_MM) & (by < (ROWS + 1) * SQUARE_MM)
    white = ~squares | ((np.floor(bx / SQUARE_MM) + np.floor(by / SQUARE_MM)) % 2 == 1)
    img = np.where(paper, np.where(white, 100.0, 15.0), 50.0)
    if laser:
        dist = X @ LASER_N - LASER_D
        stripe = np.exp(-0.5 * (dist / 0.45) ** 2) * np.where(white, 150.0, 110.0)
        img = img + np.where(paper, stripe, 0.0)
    small = cv2.resize(img, (WIDTH, HEIGHT), interpolation=cv2.INTER_AREA)
    noise = np.random.default_rng(seed).normal(0.0, 1.0, small.shape)
    return np.clip(np.round(small + noise), 0, 255).astype(np.uint8)


BOARD_TILTS = [(0, 25), (0, -25), (25, 0), (-25, 0), (20, 20), (-20, 20), (18, -22), (-15, -15)]
PLACEMENTS = {"A": (8.0, 5.0, 10.0), "B": (-20.0, 10.0, -5.0)}  # rx, ry, rz deg
STAGE_MM = (0.0, 10.0)


@dataclass(frozen=True)
class Synthetic:
    """A rendered calibration set: its manifest and the truth.

    Attributes:
        manifest: the manifest.json written.
        poses: board image name -> (R (3, 3), t (3,) mm), board -> camera.
        K: (3, 3) camera matrix (no distortion).
        laser_n, laser_d_mm: the laser plane ``n . X_c = d``, camera frame.
        velocity: (3,) unit direction a stage point moves as stage_mm grows, camera frame.
        pattern: (columns, rows, square_mm).
    """

    manifest: Path
    poses: dict[str, tuple[np.ndarray, np.ndarray]]
    K: np.ndarray = field(default_factory=lambda: K_TRUE.copy())
    laser_n: np.ndarray = field(default_factory=lambda: LASER_N.copy())
    laser_d_mm: float = LASER_D
    velocity: np.ndarray = field(default_factory=lambda: VELOCITY / np.linalg.norm(VELOCITY))
    pattern: tuple[int, int, float] = (COLUMNS, ROWS, SQUARE_MM)


def _write(folder: Path, name: str, image: np.ndarray) -> str:
    assert cv2.imwrite(str(folder / name), image)
    return name


def make_synthetic(folder: Path, *, laser_views: bool = True) -> Synthetic:
    """Render 8 tilted board views and 2 placements x 2 stage positions of laser views."""
    views: list[dict[str, Any]] = []
    poses: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for k, (rx, ry) in enumerate(BOARD_TILTS):
        R, t = pose(rotation(rx, ry), np.array([(k % 3 - 1) * 25.0, (k % 2 - 0.5) * 30.0, 200.0]))
        poses[_write(folder, f"b{k}.png", render(R, t, laser=False, seed=k))] = (R, t)
        views.append({"board": f"b{k}.png"})
    if laser_views:
        for p, (rx, ry, rz) in PLACEMENTS.items():
            for s in STAGE_MM:
                R, t0 = pose(rotation(rx, ry, rz), np.array([0.0, -4.0, 210.0]))
                t = t0 + s * VELOCITY / np.linalg.norm(VELOCITY)
                seed = 100 + int(s) + (0 if p == "A" else 50)
                board = _write(folder, f"{p}{s:g}.png", render(R, t, laser=False, seed=seed))
                on = _write(folder, f"{p}{s:g}_on.png", render(R, t, laser=True, seed=seed + 1))
                poses[board] = (R, t)
                views.append({"board": board, "laser": on, "laser_off": board, "stage_mm": s,
                              "placement": p, "reference": p == "A" and s == 0.0})
    manifest = folder / "manifest.json"
    manifest.write_text(json.dumps({
        "pattern": {"columns": COLUMNS, "rows": ROWS, "square_mm": SQUARE_MM},
        "laser_channel": "gray", "views": views}))
    return Synthetic(manifest=manifest, poses=poses)


@pytest.fixture(scope="session")
def render_synthetic() -> Callable[..., Synthetic]:
    """:func:`make_synthetic`, for tests that render their own set."""
    return make_synthetic


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory: pytest.TempPathFactory) -> Synthetic:
    return make_synthetic(tmp_path_factory.mktemp("synthetic"))


@pytest.fixture
def write_manifest(tmp_path: Path) -> Callable[..., Path]:
    """Write a manifest into tmp_path (image paths as given) and return its path."""

    def write(views: list[dict[str, Any]], *, pattern: dict[str, Any] | None = None,
              channel: str = "red", name: str = "manifest.json") -> Path:
        path = tmp_path / name
        path.write_text(json.dumps({
            "pattern": pattern or {"columns": 11, "rows": 6, "square_mm": 13.0},
            "laser_channel": channel, "views": views}))
        return path

    return write


@pytest.fixture
def render_board(tmp_path: Path) -> Callable[..., str]:
    """Render one board view into tmp_path: ``(name, tilt_deg (rx, ry, rz), centre_mm,
    *, laser=False) -> name``."""

    def draw(name: str, tilt_deg: tuple[float, float, float], centre_mm: tuple[float, ...],
             *, laser: bool = False) -> str:
        R, t = pose(rotation(*tilt_deg), np.asarray(centre_mm, dtype=float))
        return _write(tmp_path, name, render(R, t, laser=laser, seed=len(name)))

    return draw
