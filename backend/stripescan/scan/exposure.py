"""The exposure that gives a wanted stripe width, found by bisection on a rig.

Used to choose the frames of the set-point study (:mod:`stripescan.scan.setpoint`)
and the held-out verification stripes of the BPNN (:mod:`stripescan.training`).
"""

from __future__ import annotations

import numpy as np

from stripescan.devices.protocols import Rig
from stripescan.stripe.asw import measure_asw


def find_exposure_ms(
    rig: Rig,
    stage_mm: float,
    target_asw_px: float,
    *,
    steps: int = 14,
    min_effective: float = 0.5,
) -> float:
    """Exposure giving a GF ASW (interval 10) of ``target_asw_px``, by bisection on log T.

    The ASW grows monotonically with exposure (paper sec. 4) once the stripe
    is lit along its length, so bisection on the camera's exposure range finds
    it. Near the threshold it is not monotonic (the first columns to light up
    are the brightest and widest), so frames with fewer than ``min_effective``
    of their columns effective count as too dark.
    """
    lo, hi = (float(np.log(v)) for v in rig.camera.exposure_limits_ms)
    for _ in range(steps):
        mid = 0.5 * (lo + hi)
        image = rig.capture(exposure_ms=float(np.exp(mid)), stage_mm=stage_mm).image
        result = measure_asw(image, method="gf", interval=10)
        asw = result.asw
        if result.effective_columns < min_effective * result.sampled:
            asw = None
        if asw is None or asw < target_asw_px:
            lo = mid
        else:
            hi = mid
    return float(np.exp(0.5 * (lo + hi)))
