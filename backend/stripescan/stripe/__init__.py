"""Stripe width and centres: the scientific core (paper sec. 3, 6.1, 6.2).

Pure functions over (H, W) gray images whose stripe runs across the columns:

- :func:`measure_asw`: the average stripe width (ASW, eq. 3) by the BPNN
  (eq. 1-2) or by Gaussian fitting (eq. 4-8).
- :func:`extract_centers`: sub-pixel centres by the gray gravity or Steger's method.
- :func:`smoothness`: AVR and RMSE of a centre line about its moving least
  squares fit (Table 2).

Functions that use the BPNN take ``model=`` (a :class:`BpnnModel` loaded once by
the caller); without it they use :func:`default_model`, the shipped weights read
once. Training (torch) and its simulated data sets live in
:mod:`stripescan.training`, which this package never imports.
"""

from stripescan.stripe.asw import (
    AswResult,
    WidthMethod,
    measure_asw,
    measure_wide_asw,
    profile_widths,
)
from stripescan.stripe.bpnn import BpnnModel, default_model, read_model, save_model
from stripescan.stripe.centers import (
    THETA_W_PX,
    CenterMethod,
    Centers,
    extract_centers,
    gravity_rows,
    steger_rows,
)
from stripescan.stripe.gaussfit import GaussFit, column_background, gaussian_fit
from stripescan.stripe.profiles import THETA_G, Profiles, extract_profiles
from stripescan.stripe.smoothness import Smoothness, mls_fit, smoothness

__all__ = [
    "THETA_G",
    "THETA_W_PX",
    "AswResult",
    "BpnnModel",
    "CenterMethod",
    "Centers",
    "GaussFit",
    "Profiles",
    "Smoothness",
    "WidthMethod",
    "column_background",
    "extract_centers",
    "extract_profiles",
    "gaussian_fit",
    "gravity_rows",
    "default_model",
    "measure_asw",
    "measure_wide_asw",
    "mls_fit",
    "profile_widths",
    "read_model",
    "save_model",
    "smoothness",
    "steger_rows",
]
