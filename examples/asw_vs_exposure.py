"""Plot exposure time vs ASW like the paper's Fig. 4 and Fig. 6, from the simulator.

Run: .venv/bin/python examples/asw_vs_exposure.py [--out docs]
Writes fig4_profiles.png (intersection profiles of the shiny stamped part) and
fig6_materials.png (the six material plates), ASW by Gaussian fitting.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from stripescan.parts import load_part  # noqa: E402
from stripescan.sim import SimulatedRig
from stripescan.stripe import measure_asw  # noqa: E402

PLATES = ["plate_aluminum", "plate_pink_resin", "plate_stainless", "plate_black_plastic",
          "plate_matt_ceramic", "plate_brown_resin"]


def curve(rig: SimulatedRig, exposures: np.ndarray, stage_mm: float) -> np.ndarray:
    out = []
    for t in exposures:
        a = measure_asw(rig.capture(float(t), stage_mm).image, method="gf", interval=10).asw
        out.append(np.nan if a is None or a > 31 else a)
    return np.array(out)


def main(out: Path) -> list[Path]:
    out.mkdir(parents=True, exist_ok=True)
    t = np.linspace(0.25, 50.0, 60)
    fig, ax = plt.subplots(figsize=(6, 4))
    for letter, name in zip("abcdef", PLATES, strict=True):
        rig = SimulatedRig(load_part(name), seed=0)
        ax.plot(t, curve(rig, t, 30.0), label=f"({letter}) {name.removeprefix('plate_')}")
    ax.axhspan(8, 12, color="#2a9d8f", alpha=0.12)
    ax.set(xlabel="exposure time (ms)", ylabel="ASW (px)", ylim=(0, 31),
           title="Exposure time vs ASW for six materials (cf. paper Fig. 6)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    p6 = out / "fig6_materials.png"
    fig.savefig(p6, dpi=110)
    plt.close(fig)

    t = np.linspace(0.1, 12.0, 40)
    fig, ax = plt.subplots(figsize=(6, 4))
    rig = SimulatedRig(load_part("aluminum_stamped"), seed=0)
    for k, y in enumerate((3.0, 20.0, 30.0, 40.0, 50.0), start=1):
        ax.plot(t, curve(rig, t, y), label=f"A{k}: y = {y:g} mm")
    ax.set(xlabel="exposure time (ms)", ylabel="ASW (px)", ylim=(0, 31),
           title="Intersection profiles of the shiny stamped part (cf. paper Fig. 4b)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    p4 = out / "fig4_profiles.png"
    fig.savefig(p4, dpi=110)
    plt.close(fig)
    return [p4, p6]


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", type=Path, default=Path(__file__).resolve().parents[1] / "docs")
    for path in main(ap.parse_args().out):
        print(path)
