"""The torch network and its training (stripescan.training.train)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from tests.stripe.conftest import make_gaussian_frame

from stripescan.stripe.bpnn import default_model, read_model
from stripescan.stripe.profiles import extract_profiles


def test_numpy_inference_agrees_with_torch() -> None:
    torch = pytest.importorskip("torch")
    from stripescan.training.train import TorchBpnn

    model = default_model()
    frame = make_gaussian_frame(sigma_px=np.linspace(0.8, 6.0, 240),
                                amplitude=np.geomspace(70, 5000, 240))
    windows = extract_profiles(frame.image).windows
    rng = np.random.default_rng(0)
    windows = np.concatenate([windows, rng.integers(0, 256, (100, 31)).astype(np.uint8)])
    net = TorchBpnn.from_model(model).double()
    with torch.no_grad():
        expected = net(torch.as_tensor(windows, dtype=torch.float64)).numpy()
    np.testing.assert_allclose(model.widths(windows), expected, atol=1e-5, rtol=0)
    assert isinstance(model.widths(windows), np.ndarray)


def test_training_reduces_the_error_and_round_trips(tmp_path: Path) -> None:
    torch = pytest.importorskip("torch")
    torch.set_num_threads(1)
    from stripescan.stripe.bpnn import save_model
    from stripescan.stripe.gaussfit import gaussian_fit
    from stripescan.training.train import TorchBpnn, train_bpnn

    rng = np.random.default_rng(0)
    p = np.arange(31.0)
    sigma = rng.uniform(0.8, 4.0, 3000)
    amp = rng.uniform(80, 600, 3000)
    windows = np.clip(np.round(3 + amp[:, None] * np.exp(
        -0.5 * ((p - 15 - rng.uniform(-0.5, 0.5, (3000, 1))) / sigma[:, None]) ** 2)), 0, 255)
    widths = gaussian_fit(windows, background=3.0).width_px
    model, report = train_bpnn(windows, widths, epochs=6, log_every=2, seed=1)
    assert report.epochs == 6 and report.stopped == "epoch cap"
    assert report.history[-1][1] < report.history[0][1]
    assert report.val_rmse_px < 2.0
    path = tmp_path / "m.npz"
    save_model(model, path)
    again = read_model(path)
    np.testing.assert_array_equal(again.W, model.W)
    back = TorchBpnn.from_model(again).to_model()
    np.testing.assert_array_equal(back.H, model.H)
