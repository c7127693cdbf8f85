"""Simulated stripe frames for training and verifying the BPNN (paper sec. 6.1, Fig. 9).

It drives the simulator; it is used by ``stripescan train`` and the examples,
never by the measuring pipeline (no package but ``commands`` imports
:mod:`stripescan.training`).

- Training: the six material plates and the four scanned parts, each swept in
  exposure from the first effective frame to far beyond saturation, at three
  stage positions; plus synthetic profiles (:func:`synthetic_frame`) of shapes
  the simulated optics never make but real cameras do: wide unsaturated cores,
  skirts, lopsided flanks, tops clipped below 255 after a background
  subtraction. Targets are GF reference widths C* (eq. 4-8).
- Verification: the held-out stripes shaped like the paper's Fig. 9 (wave,
  random, smooth, arc), at exposures found to give a wanted GF ASW: under,
  normal and over exposed, as the paper's Table 1 columns (a)-(f).
"""

from __future__ import annotations

import itertools
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from stripescan.devices import simulated_rig
from stripescan.parts import load_part
from stripescan.scan.exposure import find_exposure_ms
from stripescan.stripe.asw import measure_asw
from stripescan.stripe.gaussfit import column_background, gaussian_fit
from stripescan.stripe.profiles import Profiles, extract_profiles

MATERIAL_PLATES = (
    "plate_aluminum",
    "plate_pink_resin",
    "plate_stainless",
    "plate_black_plastic",
    "plate_matt_ceramic",
    "plate_brown_resin",
)
SCANNED_PARTS = ("aluminum_stamped", "mickey_mouse", "brown_convex", "pink_concave")
TRAINING_PARTS = MATERIAL_PLATES + SCANNED_PARTS
VERIFICATION_PARTS = ("verify_wave", "verify_random", "verify_smooth", "verify_arc")


@dataclass(frozen=True)
class VerificationStripe:
    """One held-out stripe of Table 1.

    Attributes:
        label: Table 1 column, "a" .. "f".
        part: verification part name.
        exposure: "under", "normal" or "over".
        target_asw_px: GF ASW the exposure is searched for, px.
    """

    label: str
    part: str
    exposure: str
    target_asw_px: float


VERIFICATION_STRIPES = (
    VerificationStripe("a", "verify_wave", "normal", 10.0),
    VerificationStripe("b", "verify_random", "under", 6.0),
    VerificationStripe("c", "verify_smooth", "over", 19.0),
    VerificationStripe("d", "verify_arc", "normal", 10.0),
    VerificationStripe("e", "verify_smooth", "over", 15.0),
    VerificationStripe("f", "verify_random", "under", 5.3),
)
"""The six stripes of the paper's Fig. 9 / Table 1: (a) normal wave, (b, f) under
exposed random, (c, e) over exposed smooth, (d) normal arc."""


@dataclass(frozen=True)
class TrainingSet:
    """Profiles and their GF reference widths.

    Attributes:
        windows: (N, 31) uint8 profiles centred on their peaks.
        widths_px: (N,) float64 GF reference width C* = 6 sigma, px.
        frame: (N,) int64 index of the frame each profile comes from.
        frames: description of each frame: (part, exposure_ms, stage_mm, GF ASW px).
    """

    windows: npt.NDArray[np.uint8]
    widths_px: npt.NDArray[np.float64]
    frame: npt.NDArray[np.int64]
    frames: tuple[tuple[str, float, float, float], ...]


def reference_widths(profiles: Profiles, image: npt.NDArray[np.uint8]) -> npt.NDArray[np.float64]:
    """GF reference width C* of each profile; NaN where the fit did not converge."""
    background = column_background(image, profiles.columns)
    fit = gaussian_fit(profiles.windows, background=background, valid=profiles.valid)
    return np.where(fit.converged, fit.width_px, np.nan)


def exposure_sweep_ms(lo_ms: float, hi_ms: float, count: int) -> npt.NDArray[np.float64]:
    """``count`` exposure times, log-spaced from ``lo_ms`` to ``hi_ms``."""
    return np.geomspace(lo_ms, hi_ms, count)


def training_frames(
    *,
    seed: int = 0,
    parts: tuple[str, ...] = TRAINING_PARTS,
    exposures: int = 22,
    stages: int = 3,
    max_asw_px: float = 36.0,
    min_columns: int = 50,
) -> Iterator[tuple[str, float, float, npt.NDArray[np.uint8]]]:
    """Simulated training frames: (part, exposure_ms, stage_mm, image).

    Each part is swept upwards in exposure, log-spaced over the camera's range,
    at ``stages`` stage positions; frames with fewer than ``min_columns``
    effective columns are skipped, and a sweep ends after the first frame whose
    GF ASW (interval 10) exceeds ``max_asw_px`` (far over-exposed, beyond n = 31).
    """
    for k, name in enumerate(parts):
        part = load_part(name)
        rig = simulated_rig(part, seed + 1000 * k)
        lo, hi = rig.camera.exposure_limits_ms
        start, stop = part.scan_range_mm
        positions = np.linspace(start, stop, stages + 2)[1:-1]
        for stage_mm in positions:
            for exposure_ms in exposure_sweep_ms(lo, hi, exposures):
                image = rig.capture(exposure_ms=float(exposure_ms), stage_mm=float(stage_mm)).image
                quick = measure_asw(image, method="gf", interval=10)
                if quick.effective_columns * 10 < min_columns:
                    continue
                yield name, float(exposure_ms), float(stage_mm), image
                if quick.asw is not None and quick.asw > max_asw_px:
                    break


def training_set(
    *,
    seed: int = 0,
    column_step: int = 4,
    parts: tuple[str, ...] = TRAINING_PARTS,
    exposures: int = 22,
    stages: int = 3,
    synthetic_frames: int = 20,
    pedestal_frames: int = 20,
) -> TrainingSet:
    """Profiles of every ``column_step``-th effective column of :func:`training_frames`,
    and of every effective column of ``synthetic_frames`` synthetic frames and
    ``pedestal_frames`` glow-pedestal frames.

    Args:
        seed: simulator seed (frames are reproducible from it).
        column_step: keep one effective column in ``column_step`` (neighbours
            are nearly the same profile); the offset changes from frame to frame.
        parts, exposures, stages: the sweep, as :func:`training_frames`.
        synthetic_frames: frames of :func:`synthetic_frame` added, every column used.
        pedestal_frames: frames of :func:`pedestal_frame` added, every column used.

    Returns:
        The :class:`TrainingSet` (profiles whose GF did not converge are left out).
    """
    windows: list[npt.NDArray[np.uint8]] = []
    widths: list[npt.NDArray[np.float64]] = []
    frame_ids: list[npt.NDArray[np.int64]] = []
    frames: list[tuple[str, float, float, float]] = []
    frames_iter = itertools.chain(
        training_frames(seed=seed, parts=parts, exposures=exposures, stages=stages),
        (
            ("synthetic", 0.0, 0.0, synthetic_frame(seed=seed + 1 + k))
            for k in range(synthetic_frames)
        ),
        (
            ("pedestal", 0.0, 0.0, pedestal_frame(seed=seed + 5000 + k))
            for k in range(pedestal_frames)
        ),
    )
    for i, (name, exposure_ms, stage_mm, image) in enumerate(frames_iter):
        step = 1 if name in ("synthetic", "pedestal") else column_step
        profiles = extract_profiles(image)
        pick = np.arange(i % step, profiles.columns.size, step)
        sub = Profiles(
            columns=profiles.columns[pick],
            peak_rows=profiles.peak_rows[pick],
            peak_gray=profiles.peak_gray[pick],
            windows=profiles.windows[pick],
            image_rows=profiles.image_rows,
            sampled=profiles.sampled,
        )
        c_ref = reference_widths(sub, image)
        ok = np.isfinite(c_ref)
        windows.append(np.asarray(sub.windows[ok], dtype=np.uint8))
        widths.append(c_ref[ok])
        frame_ids.append(np.full(int(ok.sum()), len(frames), dtype=np.int64))
        frames.append((name, exposure_ms, stage_mm, float(np.mean(c_ref[ok])) if ok.any() else 0.0))
    return TrainingSet(
        windows=np.concatenate(windows) if windows else np.zeros((0, 31), np.uint8),
        widths_px=np.concatenate(widths) if widths else np.zeros(0),
        frame=np.concatenate(frame_ids) if frame_ids else np.zeros(0, np.int64),
        frames=tuple(frames),
    )


def synthetic_frame(
    *, cols: int = 1000, rows: int = 160, seed: int = 0
) -> npt.NDArray[np.uint8]:
    """(rows, cols) uint8 frame of random stripe profiles, one per column.

    Each column: a Gaussian core (sigma 0.6-5 px, log-uniform; peak 40-4000 DN
    above the dark level, log-uniform), in a third a wider Gaussian skirt
    (1.5-4 x sigma, up to 30% of the peak; haze), in another third an
    exponential one (1-30 px each side, log-uniform, up to 30%; subsurface
    scattering, glow),
    either skirt often lopsided (the far side 0, 0.3 or 3 times the near one),
    in a third lopsided flanks (sigma ratio 0.7-1.4), a dark level of 0-8 DN,
    read noise of 0.5-3 DN and shot noise, then clipped at 255 (or, in a
    quarter of the columns, at 120-255, as a saturated channel looks after a
    background subtraction) and rounded.
    """
    rng = np.random.default_rng(seed)
    r = np.arange(rows, dtype=np.float64)[:, None]
    centre = rows / 2 + rng.uniform(-0.5, 0.5, cols)
    sigma = np.exp(rng.uniform(np.log(0.6), np.log(5.0), cols))
    ratio = np.where(rng.random(cols) < 1 / 3, rng.uniform(0.7, 1.4, cols), 1.0)
    d = r - centre
    sig = np.where(d < 0, sigma, sigma * ratio)
    peak = np.exp(rng.uniform(np.log(40.0), np.log(4000.0), cols))
    profile = np.exp(-0.5 * (d / sig) ** 2)
    kind = rng.random(cols)
    skirt = np.where(kind < 0.7, rng.uniform(0.0, 0.3, cols), 0.0)
    # lopsided skirts: one side may carry much less (light scattered one way)
    skirt = np.where(d < 0, skirt, skirt * rng.choice([1.0, 0.0, 0.3, 3.0], cols))
    wide = sigma * rng.uniform(1.5, 4.0, cols)
    gauss_skirt = np.exp(-0.5 * (d / wide) ** 2)
    # subsurface scattering or glow: an exponential tail, each side its own length,
    # log-uniform 1-30 px (a plaster bust's glow runs past the 31-px window)
    length = np.exp(np.where(d < 0, rng.uniform(0.0, np.log(30.0), cols),
                             rng.uniform(0.0, np.log(30.0), cols)))
    exp_skirt = np.exp(-np.abs(d) / length)
    profile = profile + skirt * np.where(kind < 0.35, gauss_skirt, exp_skirt)
    signal = peak * profile
    signal = signal + rng.normal(0.0, 1.0, signal.shape) * np.sqrt(np.maximum(signal, 0.0) / 4.0)
    dark = rng.uniform(0.0, 8.0, cols)
    image = dark + signal + rng.normal(0.0, 1.0, signal.shape) * rng.uniform(0.5, 3.0, cols)
    top = np.where(rng.random(cols) < 0.25, rng.uniform(120.0, 255.0, cols), 255.0)
    return np.round(np.clip(image, 0.0, top)).astype(np.uint8)


def pedestal_frame(
    *, cols: int = 1000, rows: int = 200, seed: int = 0
) -> npt.NDArray[np.uint8]:
    """(rows, cols) uint8 frame of stripes on a broad glow pedestal, one per column.

    Real stripes on plaster, skin or wax (the 3DScanScience bust in
    docs/real_images.md) sit on a pedestal of light scattered far through the
    material: 3-30% of the peak, decaying over 4-40 px, so it still lifts both
    ends of the 31-pixel window, which GF folds into its width. Each column: a
    Gaussian core (sigma 0.8-5 px, log-uniform; peak 60-600 DN, log-uniform, so
    mostly unsaturated), an exponential pedestal on one side and, in most
    columns, on the other too (each its own length), speckle of contrast 0-25%,
    read noise of 0.5-3 DN, clipped at 255 and rounded.
    """
    rng = np.random.default_rng(seed)
    d = np.arange(rows, dtype=np.float64)[:, None] - (rows / 2 + rng.uniform(-0.5, 0.5, cols))
    sigma = np.exp(rng.uniform(np.log(0.8), np.log(5.0), cols))
    peak = np.exp(rng.uniform(np.log(60.0), np.log(600.0), cols))
    level = rng.uniform(0.03, 0.3, cols)
    near = np.exp(rng.uniform(np.log(4.0), np.log(40.0), cols))
    far = np.exp(rng.uniform(np.log(4.0), np.log(40.0), cols))
    far_share = rng.choice([0.0, 0.5, 1.0, 1.0], cols)
    pedestal = level * np.where(d < 0, np.exp(d / near), far_share * np.exp(-d / far))
    profile = np.exp(-0.5 * (d / sigma) ** 2) + pedestal
    speckle = rng.uniform(0.0, 0.25, cols)
    signal = peak * profile * np.maximum(1.0 + speckle * rng.standard_normal(profile.shape), 0.0)
    image = signal + rng.normal(0.0, 1.0, signal.shape) * rng.uniform(0.5, 3.0, cols)
    return np.round(np.clip(image, 0.0, 255.0)).astype(np.uint8)


@dataclass(frozen=True)
class VerificationFrame:
    """A held-out verification frame and how it was made."""

    stripe: VerificationStripe
    exposure_ms: float
    stage_mm: float
    image: npt.NDArray[np.uint8]


def verification_frames(*, seed: int = 0) -> list[VerificationFrame]:
    """The six held-out frames of Table 1, each at its searched exposure (mid scan)."""
    out = []
    for k, stripe in enumerate(VERIFICATION_STRIPES):
        part = load_part(stripe.part)
        start, stop = part.scan_range_mm
        stage_mm = 0.5 * (start + stop)
        rig = simulated_rig(part, seed + 7 + k)
        exposure_ms = find_exposure_ms(rig, stage_mm, stripe.target_asw_px)
        image = rig.capture(exposure_ms=exposure_ms, stage_mm=stage_mm).image
        out.append(VerificationFrame(stripe, exposure_ms, stage_mm, np.asarray(image)))
    return out
