"""Measuring a sensor's profile (``stripescan profile``): the stripe code over frames.

Three sources, one set of rules:

- a short exposure sweep through a rig (:func:`profile_from_sweep`): the paper's
  set-point sweep (:func:`stripescan.scan.setpoint.find_paper_set_point`) for the
  favourite width and band, then one frame per sweep exposure on the middle profile
  for the dark level, the noise floor and the widths;
- a recording (:func:`profile_from_recording`: a run folder with kept frames) or a set
  of images (:func:`profile_from_frames`): widths as they are, at the exposures they
  were taken with.

The rules (docs/sensor_profile.md):

- **dark level and noise floor**: the median and the standard deviation of the pixels
  more than :data:`BACKGROUND_GAP_PX` rows from their column's brightest pixel.
- **theta_g** = dark + max(:data:`K_NOISE` x noise, :data:`SIGNAL_SHARE` x (top - dark)).
  The first term keeps noise out: a column of ~1000 background pixels has its
  brightest one above dark + 6 sigma with a chance of about 1e-6 x 1000 = 1e-3 for
  Gaussian noise. The second is the least signal a column needs for its width to be
  measured: the BPNN is trained on profiles whose peak reaches the paper's 70 DN of
  255, so a profile keeps that share of the range above the dark level. On the
  simulator (black clamp: dark 3 DN, no spread) and on the FabScanPi frames (dark
  1 DN, 1-6 DN spread) the second term decides.
- **the widths**: GF widths 6 sigma on a window that holds the whole stripe
  (:func:`stripescan.stripe.measure_wide_asw`, so widths past the BPNN's 31-px window
  are measured) of the lit columns at the working exposure: the sweep exposure whose
  median width is nearest the favourite width, or every frame of a recording.
- **theta_w** = max(:data:`THETA_W_SHARE` x 31 px, the 95th percentile of those
  widths): the paper's 25 px is 25/31 of its 31-px window, the widest stripe whose
  window still holds it; a sensor whose normal stripes are wider keeps 95 % of them.
- **width window**: the smallest odd window of at least 31 px of which theta_w is
  that share (at most :data:`MAX_WINDOW_PX`).
- **favourite width and band**: the paper's criterion (sec. 6.2) as ``stripescan
  setpoint`` applies it: the median GF width of the brightest 10 % of the unsaturated
  effective columns; the band +-20 %.
- **the offset** at which gray is proportional to exposure (:func:`linear_offset_of`):
  on frames of the same profile at two or more exposures, each column whose peak lies
  in [theta_g, :data:`LINEAR_TOP_DN`) at two or more of them is fitted ``peak = a * t -
  offset`` (least squares, its own slope a); the profile's offset is the median over
  the columns. A camera's black clamp makes it positive (the simulator's: 40 - 3 = 37
  DN). Frames without exposures of one view (a set of images, a recording, whose
  frames are of different profiles) cannot measure it: it is taken as ``-dark`` (no
  clamp: gray above the dark level proportional).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np
import numpy.typing as npt

from stripescan.devices.protocols import Rig
from stripescan.geometry.sensorprofile import LaserChannel, SensorProfile
from stripescan.recording.replay import ReplayRig
from stripescan.scan.setpoint import (
    EXPOSURES_MS,
    band_around,
    brightest_unsaturated_width,
    find_paper_set_point,
    frame_columns,
)
from stripescan.stripe import measure_wide_asw
from stripescan.stripe.asw import WIDE_MAX_HALF_WINDOW
from stripescan.stripe.profiles import N_WINDOW

K_NOISE = 6.0
"""theta_g's noise term: this many standard deviations of the background above dark."""
SIGNAL_SHARE = 70.0 / 255.0
"""theta_g's signal term: the paper's 70 DN as a share of the 8-bit range."""
THETA_W_SHARE = 25.0 / 31.0
"""theta_w as a share of the width window: the paper's 25 px of its 31-px window."""
WIDTH_QUANTILE = 0.95
"""theta_w keeps at least this share of the working exposure's widths."""
BACKGROUND_GAP_PX = 60
"""Pixels this many rows or more from their column's peak are background."""
MAX_WINDOW_PX = 2 * WIDE_MAX_HALF_WINDOW + 1
"""The widest width window, px (the wide GF's)."""
WIDTH_INTERVAL = 4
"""Column interval of the width distribution, px."""

LINEAR_TOP_DN = 250.0
"""Peaks at or above this are left out of the offset's fit (near the clip, noise clips)."""
MIN_OFFSET_COLUMNS = 20
"""The fewest columns the offset's fit needs."""

UInt8Image = npt.NDArray[np.uint8]


def background_stats(images: Iterable[UInt8Image]) -> tuple[float, float]:
    """(dark level, noise floor), DN: median and standard deviation of the pixels at
    least :data:`BACKGROUND_GAP_PX` rows from their column's peak (every 4th column).

    Raises:
        ValueError: no background pixel (frames under 2 x gap rows high, or none).
    """
    samples = []
    for image in images:
        img = np.asarray(image)[:, ::4]
        peak = img.argmax(axis=0)
        rows = np.arange(img.shape[0])[:, None]
        samples.append(img[np.abs(rows - peak[None, :]) >= BACKGROUND_GAP_PX].astype(np.float64))
    pixels = np.concatenate(samples) if samples else np.zeros(0)
    if pixels.size == 0:
        raise ValueError(f"no background: frames need more than {2 * BACKGROUND_GAP_PX} rows")
    return float(np.median(pixels)), float(pixels.std())


def theta_g_of(dark_dn: float, noise_dn: float, top_dn: float = 255.0) -> float:
    """theta_g, DN, from the dark level and noise floor (module doc), to 0.1 DN."""
    return round(dark_dn + max(K_NOISE * noise_dn, SIGNAL_SHARE * (top_dn - dark_dn)), 1)


def linear_offset_of(images: Sequence[UInt8Image], exposures_ms: Sequence[float], *,
                     low_dn: float, high_dn: float = LINEAR_TOP_DN) -> float:
    """The offset at which gray is proportional to exposure, DN (module doc), from frames
    of one profile at ``exposures_ms``: the median over the columns of ``-b`` of each
    column's fit ``peak = a t + b`` over its peaks in [``low_dn``, ``high_dn``).

    Raises:
        ValueError: fewer than two distinct exposures, mismatched lengths, or fewer than
            :data:`MIN_OFFSET_COLUMNS` columns in range at two exposures.
    """
    t = np.asarray(exposures_ms, dtype=np.float64)
    if len(images) != t.size or np.unique(t).size < 2:
        raise ValueError(f"the offset needs frames at two or more exposures, got "
                         f"{len(images)} frames at {np.unique(t).size} exposures")
    peaks = np.stack([np.asarray(img).max(axis=0) for img in images]).astype(np.float64)
    ok = (peaks >= low_dn) & (peaks < high_dn)
    cols = np.flatnonzero(ok.sum(axis=0) >= 2)
    offsets = []
    for c in cols:
        m = ok[:, c]
        if np.unique(t[m]).size >= 2:
            offsets.append(-float(np.polyfit(t[m], peaks[m, c], 1)[1]))
    if len(offsets) < MIN_OFFSET_COLUMNS:
        raise ValueError(f"the offset needs {MIN_OFFSET_COLUMNS} columns between "
                         f"{low_dn:g} and {high_dn:g} DN at two exposures, got {len(offsets)}")
    return round(float(np.median(offsets)), 1)


def lit_widths(image: UInt8Image, theta_g: float) -> npt.NDArray[np.float64]:
    """GF widths (6 sigma, px) of the lit columns of a frame (every
    :data:`WIDTH_INTERVAL`-th), on a window that holds the whole stripe."""
    return measure_wide_asw(image, interval=WIDTH_INTERVAL, theta_g=theta_g).widths


def theta_w_of(widths_px: npt.ArrayLike) -> tuple[float, int]:
    """(theta_w px, width window px) from the working exposure's widths (module doc)."""
    w = np.asarray(widths_px, dtype=np.float64)
    high = float(np.quantile(w, WIDTH_QUANTILE)) if w.size else 0.0
    theta_w = round(max(THETA_W_SHARE * N_WINDOW, high), 1)
    window = max(N_WINDOW, math.ceil(theta_w / THETA_W_SHARE - 1e-9))
    window += 1 - window % 2  # odd: a central pixel and the same count each side
    return theta_w, int(min(window, MAX_WINDOW_PX))


def _percentiles(widths: npt.NDArray[np.float64]) -> tuple[float, float, float]:
    if widths.size == 0:
        raise ValueError("no lit column: no column reaches theta_g")
    p5, p50, p95 = (round(float(v), 2) for v in np.quantile(widths, (0.05, 0.5, 0.95)))
    return p5, p50, p95


def _profile(size_hw: tuple[int, int], channel: LaserChannel, dark: float, noise: float,
             theta_g: float, widths: npt.NDArray[np.float64], favourite: float,
             limits_ms: tuple[float, float], source: str, offset: float) -> SensorProfile:
    theta_w, window = theta_w_of(widths)
    lo, hi = band_around(favourite)
    return SensorProfile(
        width_px=int(size_hw[1]), height_px=int(size_hw[0]), laser_channel=channel,
        dark_dn=round(dark, 2), noise_dn=round(noise, 2), theta_g_dn=theta_g, offset_dn=offset,
        widths_px=_percentiles(widths), theta_w_px=theta_w, width_window_px=window,
        favourite_px=favourite, band_px=(lo, hi),
        exposure_limits_ms=(float(limits_ms[0]), float(limits_ms[1])), source=source)


def profile_from_sweep(rig: Rig, stages_mm: Sequence[float], *, frames: int = 2,
                       channel: LaserChannel = "gray", source: str = "sweep") -> SensorProfile:
    """A profile from an exposure sweep through ``rig`` on ``stages_mm`` (module doc).

    Raises:
        ValueError: no profile, nothing lit, no unsaturated column (the sweep's).
    """
    stages = [float(s) for s in stages_mm]
    if not stages:
        raise ValueError("the sweep needs at least one profile")
    lo_ms, hi_ms = rig.camera.exposure_limits_ms
    middle = stages[len(stages) // 2]
    times = [float(np.clip(t, lo_ms, hi_ms)) for t in EXPOSURES_MS]
    images = [rig.capture(t, middle).image for t in times]
    dark, noise = background_stats(images)
    theta_g = theta_g_of(dark, noise)
    offset = linear_offset_of(images, times, low_dn=theta_g)
    study = find_paper_set_point(rig, stages, frames=frames, theta_g=theta_g)
    per_exposure = [lit_widths(img, theta_g) for img in images]
    lit = [w for w in per_exposure if w.size]
    if not lit:
        raise ValueError(f"no lit column in the sweep: no column reaches theta_g = {theta_g:g}")
    working = min(lit, key=lambda w: abs(float(np.median(w)) - study.favourite_px))
    return _profile(images[0].shape, channel, dark, noise, theta_g, working,
                    study.favourite_px, (lo_ms, hi_ms), source, offset)


def profile_from_frames(images: Sequence[UInt8Image], *, channel: LaserChannel = "gray",
                        exposure_limits_ms: tuple[float, float] = (0.05, 50.0),
                        source: str = "frames",
                        exposures_ms: Sequence[float] | None = None) -> SensorProfile:
    """A profile from frames as they are: a fixed-exposure recording or a folder of
    images (module doc); ``exposure_limits_ms``: the camera's, as known;
    ``exposures_ms``: each frame's exposure where the frames are one view at two or more
    exposures (the offset is fitted on them), else None (the offset is not measured and
    taken as ``-dark``: no black clamp).

    Raises:
        ValueError: no frame, frames of mixed sizes, nothing lit, no unsaturated column;
            exposures that cannot give the offset.
    """
    if not images:
        raise ValueError("no frame to measure")
    shapes = {np.asarray(img).shape for img in images}
    if len(shapes) > 1:
        raise ValueError(f"frames of mixed sizes: {', '.join(f'{w}x{h}' for h, w in sorted(shapes))}")
    dark, noise = background_stats(images)
    theta_g = theta_g_of(dark, noise)
    widths = np.concatenate([lit_widths(img, theta_g) for img in images])
    columns = [frame_columns(img, theta_g=theta_g) for img in images]
    try:
        _, favourite = brightest_unsaturated_width([(p[~s], w[~s]) for p, w, s in columns])
    except ValueError:
        raise ValueError("no unsaturated effective column in the frames: the favourite "
                         "width needs some columns below saturation") from None
    if exposures_ms is None:
        offset = -round(dark, 1)  # not measured: no black clamp assumed
    else:
        offset = linear_offset_of(images, exposures_ms, low_dn=theta_g)
    return _profile(np.asarray(images[0]).shape, channel, dark, noise, theta_g, widths,
                    favourite, exposure_limits_ms, source, offset)


def profile_from_recording(run_dir: Path) -> SensorProfile:
    """A profile from a run folder's kept frames (:mod:`stripescan.recording.replay`),
    with the recording camera's exposure limits.

    Raises:
        stripescan.recording.replay.ReplayError: not a run folder with kept frames.
        ValueError: as :func:`profile_from_frames`.
    """
    rig = ReplayRig(run_dir)
    images = [frame.image for frame in rig.recorded()]
    return profile_from_frames(images, channel="gray",
                               exposure_limits_ms=rig.camera.exposure_limits_ms,
                               source=f"recording: {Path(run_dir).name}, {len(images)} frames")
