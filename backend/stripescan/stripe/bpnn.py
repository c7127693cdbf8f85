"""The BPNN stripe-width model, inference in numpy (paper sec. 3.1, eq. 1-2).

A 31-13-1 network without biases, as the paper writes it: the hidden layer is
``B = sigmoid(W A)`` (eq. 1) and the output ``C_v = n * sigmoid(H B)`` (eq. 2),
n = 31, so widths lie in (0, 31) px.

Input normalisation (the paper says only "normalized gray"): the 31-pixel
window centred on the column's peak, divided by the window's maximum. The
reference width C* = 6 sigma of a Gaussian fit does not change when a profile
is scaled, so the input should not either; divided by 255 instead, a dim
(under-exposed) profile reaches a bias-free network as near-zero inputs, and
the trained network missed the GF ASW of an under-exposed verification stripe
by 5% (0.4% with the peak normalisation). A saturated profile keeps its
information: its clipped top becomes a run of ones whose length is what
widens the fit.

Torch is not imported here: a frame's widths are one (V, 31) @ (31, 13)
float32 product, a row scaling and two sigmoids. Training lives in
:mod:`stripescan.training.train`.

The model is loaded once and passed (``model=``) to the functions that need it;
:func:`default_model`, the shipped weights read once, is the fallback when none
is given: a convenience for the CLI, examples and notebooks. The workstation
reads its model from ``Settings.models_dir`` at start-up.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from stripescan import resources

N_INPUT = 31
"""n: input neurons, the window length; also the output scale (px)."""
N_HIDDEN = 13
"""m: hidden neurons."""

MODEL_FILE = "bpnn.npz"
"""File name of the weights in a models directory."""


@dataclass(frozen=True)
class BpnnModel:
    """Weights of the trained 31-13-1 network.

    Attributes:
        W: (13, 31) float32 input -> hidden weights w_ij (eq. 1), on peak-normalised inputs.
        H: (13,) float32 hidden -> output weights h_k (eq. 2).
        n: output scale, px (31: the widest width the network can give).
    """

    W: npt.NDArray[np.float32]
    H: npt.NDArray[np.float32]
    n: float = float(N_INPUT)

    def __post_init__(self) -> None:
        if self.W.ndim != 2 or self.H.shape != (self.W.shape[0],):
            raise ValueError(
                f"inconsistent BPNN weights: W {self.W.shape}, H {self.H.shape}"
            )

    @functools.cached_property
    def _w_t(self) -> npt.NDArray[np.float32]:
        """(31, 13) W^T, contiguous float32."""
        return np.ascontiguousarray(self.W.T.astype(np.float32))

    def widths(
        self, windows: npt.NDArray[Any], *, peak: npt.NDArray[Any] | None = None
    ) -> npt.NDArray[np.float32]:
        """Width C_v of each profile (eq. 1-2).

        Args:
            windows: (V, 31) gray on the 0..255 scale (uint8 or float), centred on
                the peak; each is divided by its own maximum (``A = X_v / max X_v``).
            peak: (V,) the maximum of each window, when the caller knows it
                (:attr:`Profiles.peak_gray`); computed otherwise.

        Returns:
            (V,) float32 widths, px, in (0, n).
        """
        if windows.ndim != 2 or windows.shape[1] != self.W.shape[1]:
            raise ValueError(
                f"expected (V, {self.W.shape[1]}) windows, got shape {windows.shape}"
            )
        if windows.shape[0] == 0:
            return np.zeros(0, dtype=np.float32)
        x = windows.astype(np.float32, copy=False)
        top = (windows.max(axis=1) if peak is None else peak).astype(np.float32)
        np.maximum(top, np.float32(1.0), out=top)
        z = x @ self._w_t  # W X_v, then / max X_v: the same as W A
        z /= top[:, None]
        hidden = _sigmoid(z)  # B, eq. 1
        return np.float32(self.n) * _sigmoid(hidden @ self.H)  # C_v, eq. 2


def _sigmoid(z: npt.NDArray[np.float32]) -> npt.NDArray[np.float32]:
    """1 / (1 + exp(-z)), written with tanh so large |z| cannot overflow."""
    out = np.tanh(z * np.float32(0.5))
    out *= np.float32(0.5)
    out += np.float32(0.5)
    return out


def save_model(model: BpnnModel, path: str | Path) -> None:
    """Write the weights to an ``.npz`` file (W, H, n)."""
    np.savez(Path(path), W=model.W, H=model.H, n=np.float64(model.n))


def read_model(path: str | Path) -> BpnnModel:
    """Read weights written by :func:`save_model`.

    Raises:
        FileNotFoundError: no model at ``path`` (run ``stripescan train``).
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no BPNN model at {path}; run `stripescan train`")
    with np.load(path) as data:
        return BpnnModel(
            W=np.asarray(data["W"], dtype=np.float32),
            H=np.asarray(data["H"], dtype=np.float32),
            n=float(data["n"]),
        )


def default_model_path() -> Path:
    """The shipped weights: ``bpnn.npz`` in the package's models directory."""
    return resources.models_dir() / MODEL_FILE


@functools.lru_cache(maxsize=1)
def default_model() -> BpnnModel:
    """The shipped BPNN, read once per process (the fallback of every ``model=None``).

    Raises:
        FileNotFoundError: the package ships no model (run ``stripescan train``).
    """
    return read_model(default_model_path())
