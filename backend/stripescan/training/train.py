"""Training the 31-13-1 BPNN with torch (paper sec. 3.3, eq. 9-13).

Plain gradient descent, learning rate eta = 0.5, on the squared width error of
eq. 9 with widths scaled by 1/n, ``E = 1/2 sum_v ((C_v - C*_v) / n)^2`` summed
over a minibatch: each profile then moves the weights as one update of eq.
11-12 with eta = 0.5 would (the paper's per-profile updates, accumulated over
32 profiles), and the 1/n scale keeps that step stable. Autograd gives the
gradients of eq. 11-12. Training stops when the RMS width error on the
training set falls below a threshold or at the epoch cap. The only module of
the package that imports torch.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt
import torch

from stripescan.stripe.bpnn import N_HIDDEN, N_INPUT, BpnnModel

LEARNING_RATE = 0.5
"""eta of eq. 10 (paper sec. 6.1)."""


class TorchBpnn(torch.nn.Module):
    """The paper's network in torch: no biases, sigmoid hidden and output layers (eq. 1-2)."""

    def __init__(self, n_input: int = N_INPUT, n_hidden: int = N_HIDDEN) -> None:
        super().__init__()
        self.n = float(n_input)
        self.hidden = torch.nn.Linear(n_input, n_hidden, bias=False)  # W
        self.output = torch.nn.Linear(n_hidden, 1, bias=False)  # H

    def forward(self, gray: torch.Tensor) -> torch.Tensor:
        """Widths C_v, px, of (V, 31) windows of gray 0..255, each divided by its maximum."""
        a = gray / gray.amax(dim=1, keepdim=True).clamp_min(1.0)
        b = torch.sigmoid(self.hidden(a))
        return self.n * torch.sigmoid(self.output(b)).squeeze(-1)

    def to_model(self) -> BpnnModel:
        """The trained weights as a numpy :class:`BpnnModel`."""
        return BpnnModel(
            W=self.hidden.weight.detach().cpu().numpy().astype(np.float32),
            H=self.output.weight.detach().cpu().numpy()[0].astype(np.float32),
            n=self.n,
        )

    @classmethod
    def from_model(cls, model: BpnnModel) -> TorchBpnn:
        """A torch module holding the weights of ``model``."""
        net = cls(model.W.shape[1], model.W.shape[0])
        net.n = float(model.n)
        with torch.no_grad():
            net.hidden.weight.copy_(torch.from_numpy(np.asarray(model.W, dtype=np.float32)))
            net.output.weight.copy_(torch.from_numpy(np.asarray(model.H, dtype=np.float32))[None])
        return net


@dataclass(frozen=True)
class TrainReport:
    """How a training run went.

    Attributes:
        epochs: epochs run.
        stopped: "error threshold" or "epoch cap".
        train_rmse_px: RMS width error on the training profiles, px.
        val_rmse_px: RMS width error on the held-back validation profiles, px.
        val_mean_abs_px: mean absolute width error on them, px.
        samples: training profiles; val_samples: validation profiles.
        seconds: wall time of the training.
        history: (epoch, train RMSE px) at every ``log_every`` epochs.
    """

    epochs: int
    stopped: str
    train_rmse_px: float
    val_rmse_px: float
    val_mean_abs_px: float
    samples: int
    val_samples: int
    seconds: float
    learning_rate: float
    batch_size: int
    seed: int
    history: list[tuple[int, float]] = field(default_factory=list)


def use_threads(threads: int) -> str:
    """Let torch train on ``threads`` CPU threads; returns torch's version (for the record)."""
    torch.set_num_threads(threads)
    return str(torch.__version__)


def train_bpnn(
    windows: npt.NDArray[Any],
    widths_px: npt.NDArray[np.float64],
    *,
    seed: int = 0,
    epochs: int = 300,
    batch_size: int = 32,
    learning_rate: float = LEARNING_RATE,
    target_rmse_px: float = 0.1,
    val_fraction: float = 0.1,
    log_every: int = 10,
    progress: Callable[[int, float], None] | None = None,
) -> tuple[BpnnModel, TrainReport]:
    """Train the 31-13-1 network on GF reference widths (eq. 9-13).

    Args:
        windows: (N, 31) gray profiles 0..255 centred on their peaks.
        widths_px: (N,) reference widths C*, px; clipped to (0, 0.985 n), the
            range a sigmoid output scaled by n can reach.
        seed: seed of the initial weights, the validation split and the shuffles.
        epochs: epoch cap.
        batch_size: profiles per gradient step.
        learning_rate: eta of eq. 10.
        target_rmse_px: stop once the training RMS width error is below this, px.
        val_fraction: share of profiles held back for validation.
        log_every: epochs between history entries (and ``progress`` calls).
        progress: called with (epoch, train RMSE px) every ``log_every`` epochs.

    Returns:
        The trained :class:`BpnnModel` and its :class:`TrainReport`.
    """
    torch.manual_seed(seed)
    gen = torch.Generator().manual_seed(seed)
    x_all = torch.as_tensor(np.asarray(windows, dtype=np.float32))
    net = TorchBpnn(x_all.shape[1])
    n = net.n
    y_all = torch.as_tensor(np.clip(np.asarray(widths_px, np.float32), 0.0, 0.985 * n))
    order = torch.randperm(x_all.shape[0], generator=gen)
    n_val = int(round(val_fraction * x_all.shape[0]))
    val_idx, tr_idx = order[:n_val], order[n_val:]
    x_tr, y_tr = x_all[tr_idx], y_all[tr_idx]
    x_val, y_val = x_all[val_idx], y_all[val_idx]
    opt = torch.optim.SGD(net.parameters(), lr=learning_rate)
    history: list[tuple[int, float]] = []
    stopped = "epoch cap"
    t0 = time.perf_counter()
    epoch = 0
    train_rmse = float("nan")
    for epoch in range(1, epochs + 1):  # noqa: B007 - epoch is reported after the loop
        perm = torch.randperm(x_tr.shape[0], generator=gen)
        for start in range(0, x_tr.shape[0], batch_size):
            batch = perm[start : start + batch_size]
            opt.zero_grad()
            err = (net(x_tr[batch]) - y_tr[batch]) / n
            loss = 0.5 * (err * err).sum()  # eq. 9 over the batch, widths / n
            loss.backward()
            opt.step()
        if epoch % log_every == 0 or epoch == epochs:
            train_rmse = _rmse(net, x_tr, y_tr)
            history.append((epoch, train_rmse))
            if progress is not None:
                progress(epoch, train_rmse)
            if train_rmse < target_rmse_px:
                stopped = "error threshold"
                break
    seconds = time.perf_counter() - t0
    train_rmse = _rmse(net, x_tr, y_tr)
    with torch.no_grad():
        val_err = (net(x_val) - y_val).numpy() if n_val else np.zeros(0)
    report = TrainReport(
        epochs=epoch,
        stopped=stopped,
        train_rmse_px=train_rmse,
        val_rmse_px=float(np.sqrt(np.mean(val_err**2))) if n_val else float("nan"),
        val_mean_abs_px=float(np.mean(np.abs(val_err))) if n_val else float("nan"),
        samples=int(x_tr.shape[0]),
        val_samples=int(n_val),
        seconds=seconds,
        learning_rate=learning_rate,
        batch_size=batch_size,
        seed=seed,
        history=history,
    )
    return net.to_model(), report


def _rmse(net: TorchBpnn, x: torch.Tensor, y: torch.Tensor) -> float:
    with torch.no_grad():
        return float(torch.sqrt(torch.mean((net(x) - y) ** 2)))
