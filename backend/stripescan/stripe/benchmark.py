"""Timings of the stripe pipeline on a 1280 x 960 frame (for ``stripescan bench``).

The frame is synthetic and fixed (seeded), so the figures compare across
machines and commits: a wave-shaped stripe across all columns with Gaussian
profiles (sigma 1.2-2.2 px), part of it saturated, a dark gap of 10% of the
columns, a 3 DN dark level and 1.5 DN read noise. Each figure is the median of
``repeats`` calls timed with ``time.perf_counter``.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np
import numpy.typing as npt

from stripescan.stripe.asw import measure_asw
from stripescan.stripe.bpnn import BpnnModel, default_model
from stripescan.stripe.centers import extract_centers
from stripescan.stripe.profiles import extract_profiles


def benchmark_frame(
    *, rows: int = 960, cols: int = 1280, seed: int = 0
) -> npt.NDArray[np.uint8]:
    """(rows, cols) uint8 synthetic stripe frame (see the module docstring)."""
    rng = np.random.default_rng(seed)
    c = np.arange(cols)
    centre = rows / 2 + 0.15 * rows * np.sin(2 * np.pi * c / 700.0)
    sigma = 1.7 + 0.5 * np.sin(2 * np.pi * c / 311.0)
    amplitude = 220.0 + 160.0 * np.sin(2 * np.pi * c / 530.0)
    amplitude[(c > 0.45 * cols) & (c < 0.55 * cols)] = 0.0
    r = np.arange(rows, dtype=np.float32)[:, None]
    core = np.exp(-0.5 * ((r - centre.astype(np.float32)) / sigma.astype(np.float32)) ** 2)
    image = 3.0 + amplitude.astype(np.float32) * core
    image += rng.normal(0.0, 1.5, size=(rows, cols)).astype(np.float32)
    return np.clip(np.round(image), 0, 255).astype(np.uint8)


def _median_ms(fn: Callable[[], object], repeats: int) -> float:
    fn()  # warm caches and lazy imports
    times = np.empty(repeats)
    for i in range(repeats):
        t0 = time.perf_counter()
        fn()
        times[i] = time.perf_counter() - t0
    return float(np.median(times) * 1e3)


def run_stripe_benchmarks(
    repeats: int = 200, *, model: BpnnModel | None = None
) -> dict[str, float]:
    """Time ASW (BPNN and GF), profiles and centres on the benchmark frame.

    Args:
        repeats: calls per fast figure; the slow ones (GF, Steger) use a twentieth.
        model: BPNN weights; :func:`~stripescan.stripe.bpnn.default_model` when None.

    Returns:
        Milliseconds per frame, by name (``*_ms``), the GF / BPNN time ratio at
        interval 1, and the number of effective columns of the frame.
    """
    image = benchmark_frame()
    net = model if model is not None else default_model()
    slow = max(3, repeats // 20)
    bpnn_1 = _median_ms(lambda: measure_asw(image, interval=1, model=net), repeats)
    bpnn_10 = _median_ms(lambda: measure_asw(image, interval=10, model=net), repeats)
    gf_1 = _median_ms(lambda: measure_asw(image, method="gf", interval=1), slow)
    gf_10 = _median_ms(lambda: measure_asw(image, method="gf", interval=10), repeats // 4 or 1)
    return {
        "profiles_interval1_ms": _median_ms(lambda: extract_profiles(image), repeats),
        "bpnn_asw_interval1_ms": bpnn_1,
        "bpnn_asw_interval10_ms": bpnn_10,
        "gf_asw_interval1_ms": gf_1,
        "gf_asw_interval10_ms": gf_10,
        "gf_over_bpnn_interval1": gf_1 / bpnn_1,
        "centers_gravity_ms": _median_ms(lambda: extract_centers(image, model=net), repeats),
        "centers_steger_ms": _median_ms(
            lambda: extract_centers(image, method="steger", model=net), slow
        ),
        "effective_columns": float(measure_asw(image, model=net).effective_columns),
    }
