"""``stripescan train``: regenerate the BPNN training data and retrain the model.

Renders the training frames with the simulator, computes their GF reference
widths, trains the 31-13-1 network (torch, one thread) and writes
``bpnn.npz``, ``bpnn_training.json`` and ``MODEL_CARD.md`` to ``--out`` (the
package's models directory by default: ``models/`` in a source tree). The
held-out verification stripes are measured with the new model and their ASW
deviations go into the card.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from stripescan import resources
from stripescan.commands import UsageError, emit, require_extra
from stripescan.stripe.bpnn import BpnnModel, save_model


def add_arguments(parser: argparse.ArgumentParser) -> None:
    default = resources.models_dir()
    parser.add_argument(
        "--out", "--models-dir", dest="out", default=str(default),
        help=f"output directory (default {default})",
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of data and training")
    parser.add_argument("--epochs", type=int, default=300, help="epoch cap (default 300)")
    parser.add_argument(
        "--target-rmse-px",
        type=float,
        default=0.1,
        help="stop when the training RMS width error is below this, px (default 0.1)",
    )
    parser.add_argument(
        "--quick",
        action="store_true",
        help="a small data set and few epochs: checks the pipeline, not a usable model",
    )
    parser.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")


def run(args: argparse.Namespace) -> int:
    require_extra("torch", "train", what="training")
    from stripescan.training.simdata import MATERIAL_PLATES, TRAINING_PARTS, training_set
    from stripescan.training.train import train_bpnn, use_threads

    if args.epochs < 1:
        raise UsageError(f"--epochs must be >= 1, got {args.epochs}")
    if args.threads < 1:
        raise UsageError(f"--threads must be >= 1, got {args.threads}")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out}: not a directory")
    out.mkdir(parents=True, exist_ok=True)
    torch_version = use_threads(args.threads)
    quiet = getattr(args, "json", False)

    def say(text: str) -> None:
        if not quiet:
            print(text, file=sys.stderr, flush=True)

    parts = MATERIAL_PLATES[:2] if args.quick else TRAINING_PARTS
    exposures, stages, synthetic_frames, pedestal_frames = (
        (8, 1, 1, 1) if args.quick else (22, 3, 20, 20))
    epochs = min(args.epochs, 3) if args.quick else args.epochs
    t0 = time.perf_counter()
    data = training_set(
        seed=args.seed,
        parts=parts,
        exposures=exposures,
        stages=stages,
        synthetic_frames=synthetic_frames,
        pedestal_frames=pedestal_frames,
    )
    data_s = time.perf_counter() - t0
    say(f"training data: {data.widths_px.size} profiles from {len(data.frames)} frames "
        f"in {data_s:.1f} s")
    model, report = train_bpnn(
        data.windows,
        data.widths_px,
        seed=args.seed,
        epochs=epochs,
        target_rmse_px=args.target_rmse_px,
        progress=lambda e, r: say(f"epoch {e}: training RMS width error {r:.3f} px"),
    )
    verification = verify_model(model, seed=args.seed)
    widths = data.widths_px
    source = np.array([data.frames[i][0] for i in data.frame])
    summary: dict[str, Any] = {
        "model": "bpnn.npz",
        "seed": args.seed,
        "quick": bool(args.quick),
        "data": {
            "parts": list(parts),
            "exposures_per_sweep": exposures,
            "stage_positions": stages,
            "frames": len(data.frames),
            "synthetic_frames": synthetic_frames,
            "profiles": int(widths.size),
            "synthetic_profiles": int((source == "synthetic").sum()),
            "pedestal_frames": pedestal_frames,
            "pedestal_profiles": int((source == "pedestal").sum()),
            "seconds": round(data_s, 1),
            "width_percentiles_px": {
                str(q): round(float(np.percentile(widths, q)), 2) for q in (0, 5, 25, 50, 75, 95, 100)
            },
            "above_n_px": int((widths > 31).sum()),
        },
        "training": {k: v for k, v in asdict(report).items() if k != "history"},
        "target_rmse_px": args.target_rmse_px,
        "history": report.history,
        "verification": verification,
        "environment": {
            "python": platform.python_version(),
            "numpy": np.__version__,
            "torch": torch_version,
            "threads": args.threads,
        },
    }
    save_model(model, out / "bpnn.npz")
    (out / "bpnn_training.json").write_text(json.dumps(summary, indent=2) + "\n")
    (out / "MODEL_CARD.md").write_text(render_model_card(summary))
    worst = max((float(v["relative_deviation"]) for v in verification), default=0.0)
    text = (
        f"wrote {out / 'bpnn.npz'}: {report.epochs} epochs ({report.stopped}), "
        f"validation RMS width error {report.val_rmse_px:.3f} px; worst verification "
        f"ASW deviation {worst * 100:.2f}%"
    )
    emit(args, summary, text)
    return 0


def verify_model(model: BpnnModel, *, seed: int = 0) -> list[dict[str, Any]]:
    """GF vs BPNN ASW of ``model`` on the held-out verification stripes (Table 1)."""
    from stripescan.stripe.asw import measure_asw
    from stripescan.training.simdata import verification_frames

    rows: list[dict[str, Any]] = []
    for vf in verification_frames(seed=seed):
        gf = measure_asw(vf.image, method="gf")
        nn = measure_asw(vf.image, method="bpnn", model=model)
        if gf.asw is None or nn.asw is None:
            continue
        rows.append(
            {
                "label": vf.stripe.label,
                "part": vf.stripe.part,
                "exposure": vf.stripe.exposure,
                "exposure_ms": round(vf.exposure_ms, 4),
                "asw_gf_px": round(gf.asw, 4),
                "asw_bpnn_px": round(nn.asw, 4),
                "deviation_px": round(abs(nn.asw - gf.asw), 4),
                "relative_deviation": round(abs(nn.asw - gf.asw) / gf.asw, 5),
                "column_rmse_px": round(float(np.sqrt(np.mean((nn.widths - gf.widths) ** 2))), 4),
                "effective_columns": gf.effective_columns,
            }
        )
    return rows


def render_model_card(summary: dict[str, Any]) -> str:
    """MODEL_CARD.md of a training run, from its summary."""
    d, t = summary["data"], summary["training"]
    rows = "\n".join(
        f"| ({v['label']}) | {v['part']} | {v['exposure']} | {v['exposure_ms']:.3f} | "
        f"{v['effective_columns']} | "
        f"{v['asw_gf_px']:.3f} | {v['asw_bpnn_px']:.3f} | {v['relative_deviation'] * 100:.2f}% | "
        f"{v['column_rmse_px']:.3f} |"
        for v in summary["verification"]
    )
    pct = d["width_percentiles_px"]
    quick = (
        "\n**This is a `--quick` model (a pipeline check), not the shipped one.**\n"
        if summary["quick"]
        else ""
    )
    return f"""# BPNN stripe-width model (`bpnn.npz`)
{quick}
Written by `stripescan train --seed {summary['seed']}`; rerun it to regenerate the
data and this model (about {d['seconds'] + t['seconds']:.0f} s on one core). Numbers
below are from that run.

## Model

The paper's network (Zhou et al., Sensors 2020, sec. 3.1): 31 inputs, 13
sigmoid hidden neurons, one sigmoid output scaled by n = 31 px, no biases
(eq. 1-2). Input: the 31-pixel window of a column centred on its peak (the
extreme value method; the middle of a saturated plateau), divided by the
window's maximum. Weights `W` (13 x 31) and `H` (13,) in `bpnn.npz`; numpy
inference in `stripescan.stripe.bpnn`, torch only for training.

## Data

- Simulated frames (`stripescan.training.simdata`), as the paper trains on
  real ones: the six material plates and the four scanned parts
  ({', '.join(d['parts'])}), each swept in exposure over the camera's range
  ({d['exposures_per_sweep']} log-spaced steps, until far beyond saturation) at
  {d['stage_positions']} stage positions; one effective column (peak >= theta_g = 70)
  in four per frame.
- Synthetic profiles (`simdata.synthetic_frame`, {d['synthetic_frames']} frames of
  1000 columns, every effective column): {d['synthetic_profiles']} profiles of shapes
  the simulated optics never make but real cameras do: wide unsaturated
  cores, Gaussian and exponential (scattering) skirts, often one-sided,
  lopsided flanks, tops clipped below 255 (a saturated channel after a
  background subtraction). Without them the network missed GF by 6-9% on the
  real FabScan frames; with them, by about 1% (docs/real_images.md).
- Glow pedestals (`simdata.pedestal_frame`, {d['pedestal_frames']} frames of 1000
  columns): {d['pedestal_profiles']} profiles of a core on a broad pedestal of light
  scattered far through the material (3-30% of the peak, 4-40 px long, one or
  both sides), with speckle, and one simulated column in four instead of six
  so the simulated stripes keep their weight. Without them the network read
  the real plaster bust (3dss_laser.png) 7% narrower than GF; with them, about
  3% (GF folds the pedestal into sigma, and the network learns to).
- {d['frames']} frames, {d['profiles']} profiles in all; 10% held back for validation.
- Targets: the GF reference width C* = 6 sigma (Gauss-Newton, eq. 4-8, dark
  level subtracted), clipped to 0.985 n = 30.5 px. Width percentiles (0, 5, 25, 50,
  75, 95, 100): {', '.join(f"{pct[k]:.1f}" for k in pct)} px; {d['above_n_px']}
  profiles are wider than n = 31 px.
- Held out: the verification parts (wave, random, smooth, arc) never enter training.

## Training

Gradient descent, learning rate 0.5, minibatches of {t['batch_size']}, loss eq. 9 on
widths / n summed over the batch, seed {t['seed']}. Stopped after {t['epochs']} epochs
({t['stopped']}; the other stop is a training RMS error below
{summary['target_rmse_px']:g} px). Training RMS width
error {t['train_rmse_px']:.3f} px, validation RMS {t['val_rmse_px']:.3f} px (mean
absolute {t['val_mean_abs_px']:.3f} px) over {t['val_samples']} profiles;
{t['seconds']:.0f} s.

## Verification (held-out stripes, like the paper's Fig. 9 / Table 1)

| stripe | part | exposure | T (ms) | effective columns | ASW GF (px) | ASW BPNN (px) | deviation | column RMSE (px) |
| --- | --- | --- | --- | --- | --- | --- | --- | --- |
{rows}

`docs/table1.md` has the full table with timings, `docs/real_images.md` the
check on real camera frames.

## Limits

- Output range: the sigmoid output times n gives widths in (0, 31) px, and the
  targets were clipped at 30.5 px, so a profile wider than about 30 px reads
  about 30.5 px whatever its true width. The 31-pixel window is the same
  limit for GF: it cannot see the flanks of a stripe much wider than the window.
- What the workstation does with wider stripes: they are beyond theta_w = 25 px,
  so they give no centre point (`extract_centers` skips them); a frame made of
  them has an ASW that clips near 30 px, far above the 8-12 px window. The
  paper's linear iteration then divides the exposure by at least its recovery
  factor of 4; our secant controller measures such a frame again by GF on a
  window sized to the stripe (`stripe.measure_wide_asw`: up to 241 px, widths
  up to 120 px) and steps on that width (docs/control.md).
- Trained on the simulator's sensor (black level 3 DN, 8-bit): on a camera with
  another dark level, subtract a laser-off frame (`--background`) first.
- Profiles within 15 rows of the top or bottom edge see black (0) beyond the
  image, which the network reads as a narrower stripe.
"""
