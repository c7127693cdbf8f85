"""The BPNN: shipped weights and accuracy against GF (Table 1); torch is in tests/training."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from stripescan.stripe import measure_asw
from stripescan.stripe.bpnn import (
    N_HIDDEN,
    N_INPUT,
    default_model,
    default_model_path,
    read_model,
)


def test_shipped_model_is_the_papers_31_13_1() -> None:
    model = default_model()
    assert default_model_path().is_file()
    assert default_model() is model  # read once
    assert model.W.shape == (N_HIDDEN, N_INPUT) == (13, 31)
    assert model.H.shape == (13,)
    assert model.n == 31.0
    assert (default_model_path().parent / "MODEL_CARD.md").is_file()


def test_bpnn_follows_gf_on_gaussian_frames(gaussian_frame) -> None:
    for amplitude in (120.0, 230.0, 700.0):  # unsaturated and saturated
        frame = gaussian_frame(sigma_px=np.linspace(0.9, 2.5, 240), amplitude=amplitude)
        gf = measure_asw(frame.image, method="gf")
        nn = measure_asw(frame.image, method="bpnn")
        np.testing.assert_array_equal(gf.columns, nn.columns)
        assert gf.asw is not None and nn.asw is not None
        assert abs(nn.asw - gf.asw) / gf.asw < 0.03


def test_table1_bpnn_within_2_percent_of_gf_on_held_out_stripes() -> None:
    """Acceptance 2: the six verification stripes of the paper's Fig. 9 / Table 1."""
    from stripescan.training.simdata import verification_frames

    for vf in verification_frames(seed=0):
        gf = measure_asw(vf.image, method="gf")
        nn = measure_asw(vf.image, method="bpnn")
        assert gf.asw is not None and nn.asw is not None
        assert abs(nn.asw - gf.asw) / gf.asw < 0.02, vf.stripe


def test_bpnn_follows_gf_on_glow_pedestals_it_never_saw() -> None:
    """Stripes on a broad glow pedestal (simdata.pedestal_frame, a seed outside the
    training set's 5000..5019): GF folds the pedestal into its width and the
    network follows it, on the columns within theta_w, within 1.5% (measured: 0.2%;
    the model trained without such profiles missed by 2-3%)."""
    from stripescan.stripe import THETA_W_PX
    from stripescan.training.simdata import pedestal_frame

    for seed in (123, 456):
        image = pedestal_frame(seed=seed, cols=400)
        gf = measure_asw(image, method="gf")
        nn = measure_asw(image, method="bpnn")
        within = gf.widths <= THETA_W_PX
        assert within.sum() > 300
        assert abs(nn.widths[within].mean() / gf.widths[within].mean() - 1) < 0.015


def test_output_range_stops_at_n(gaussian_frame) -> None:
    frame = gaussian_frame(sigma_px=6.0, amplitude=50000.0)  # far over-exposed, GF far above 31
    gf = measure_asw(frame.image, method="gf")
    nn = measure_asw(frame.image, method="bpnn")
    assert gf.asw is not None and gf.asw > 31.0
    assert (nn.widths < 31.0).all() and (nn.widths > 28.0).all()


def test_empty_and_malformed_windows() -> None:
    model = default_model()
    assert model.widths(np.zeros((0, 31), np.uint8)).shape == (0,)
    with pytest.raises(ValueError, match=r"expected \(V, 31\) windows"):
        model.widths(np.zeros((4, 30), np.uint8))
    with pytest.raises(FileNotFoundError, match="stripescan train"):
        read_model(Path("/nonexistent/bpnn.npz"))


def test_the_hot_path_does_not_import_torch() -> None:
    import subprocess
    import sys

    code = (
        "import sys, numpy as np\n"
        "from stripescan.stripe import measure_asw, extract_centers\n"
        "image = np.zeros((64, 64), np.uint8); image[30:33] = 200\n"
        "measure_asw(image); extract_centers(image)\n"
        "assert 'torch' not in sys.modules, 'torch imported'\n"
        "assert 'stripescan.sim' not in sys.modules, 'simulator imported'\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
