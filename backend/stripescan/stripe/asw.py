"""Average stripe width (ASW) of a frame (paper sec. 3, eq. 3)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

from stripescan.stripe.bpnn import BpnnModel, load_model
from stripescan.stripe.gaussfit import column_background, gaussian_fit
from stripescan.stripe.profiles import THETA_G, Profiles, extract_profiles

WidthMethod = Literal["bpnn", "gf"]


@dataclass(frozen=True)
class AswResult:
    """ASW of one frame and the widths it averages.

    Attributes:
        asw: mean width C_avr of the effective columns, px (eq. 3); None when
            no column is effective.
        widths: (V,) float64 width C_v of each effective column, px.
        columns: (V,) int64 their image columns (whatever the interval).
        method: "bpnn" or "gf".
        interval: sampling interval, px.
        theta_g: effectiveness threshold used, DN.
        sampled: columns examined.
        edge_columns: effective columns whose 31-px window crosses the image edge.
        reason: why ``asw`` is None, else None.
    """

    asw: float | None
    widths: npt.NDArray[np.float64]
    columns: npt.NDArray[np.int64]
    method: WidthMethod
    interval: int
    theta_g: float
    sampled: int
    edge_columns: int
    reason: str | None = None

    @property
    def effective_columns(self) -> int:
        """V, the number of effective columns."""
        return int(self.columns.size)


def profile_widths(
    profiles: Profiles,
    image: npt.NDArray[Any],
    *,
    method: WidthMethod = "bpnn",
    model: BpnnModel | None = None,
) -> npt.NDArray[np.float64]:
    """Width of each effective profile, px: BPNN C_v (eq. 2) or GF C* = 6 sigma.

    Args:
        profiles: the frame's effective profiles.
        image: (H, W) the frame they come from (GF reads its background there).
        method: "bpnn" or "gf".
        model: BPNN weights; the shipped model by default.

    Returns:
        (V,) float64 widths, px.
    """
    if method == "bpnn":
        net = model if model is not None else load_model()
        return net.widths(profiles.windows, peak=profiles.peak_gray).astype(np.float64)
    if method == "gf":
        background = column_background(image, profiles.columns)
        fit = gaussian_fit(profiles.windows, background=background, valid=profiles.valid)
        return fit.width_px
    raise ValueError(f"unknown width method {method!r}; expected 'bpnn' or 'gf'")


def measure_asw(
    image: npt.ArrayLike,
    *,
    method: WidthMethod = "bpnn",
    interval: int = 1,
    theta_g: float = THETA_G,
    model: BpnnModel | None = None,
) -> AswResult:
    """ASW of a stripe image: the mean width over effective columns (eq. 3).

    Args:
        image: (H, W) gray image, 0..255 scale, stripe across the columns.
        method: "bpnn" (real time) or "gf" (the Gaussian-fit reference).
        interval: sampling interval, px (the paper controls at 10).
        theta_g: minimum peak gray of an effective column, DN.
        model: BPNN weights; the shipped model by default.

    Returns:
        The :class:`AswResult`; ``asw`` is None with a ``reason`` when no column
        reaches ``theta_g``.
    """
    img = np.asarray(image)
    profiles = extract_profiles(img, theta_g=theta_g, interval=interval)
    widths = profile_widths(profiles, img, method=method, model=model)
    reason = None
    asw: float | None = None
    if widths.size:
        asw = float(widths.mean())
    else:
        reason = (
            f"no effective column: the brightest pixel of all {profiles.sampled} "
            f"sampled columns is below theta_g = {theta_g:g}"
        )
    return AswResult(
        asw=asw,
        widths=widths,
        columns=profiles.columns,
        method=method,
        interval=interval,
        theta_g=float(theta_g),
        sampled=profiles.sampled,
        edge_columns=int(profiles.edge.sum()),
        reason=reason,
    )
