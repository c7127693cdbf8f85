"""Regenerate the sample parts' geometry files (run from anywhere; deterministic).

- mickey_mouse.stl: a head and two ears (sphere caps) on a base plate, as
  overlapping closed shells (the loader keeps the top surface; no union needed).
- verify_random.png: a 16-bit height map of smooth random bumps (seed 7).
"""

from pathlib import Path

import cv2
import numpy as np
import trimesh

HERE = Path(__file__).resolve().parent


def mickey() -> None:
    base = trimesh.creation.box(extents=(88.0, 74.0, 2.0))
    base.apply_translation((0.0, 37.0, 1.0))
    head = trimesh.creation.icosphere(subdivisions=5, radius=30.0)
    head.apply_translation((0.0, 31.0, -10.0))
    shells = [base, head]
    for sx in (-1.0, 1.0):
        ear = trimesh.creation.icosphere(subdivisions=4, radius=16.0)
        ear.apply_translation((sx * 27.0, 58.0, -4.0))
        shells.append(ear)
    mesh = trimesh.util.concatenate(shells)
    mesh.export(HERE / "mickey_mouse.stl")


def random_bumps() -> None:
    rng = np.random.default_rng(7)
    noise = rng.standard_normal((50 * 4 + 1, 100 * 4 + 1))
    smooth = cv2.GaussianBlur(noise, (0, 0), sigmaX=9.0)
    smooth = (smooth - smooth.min()) / (smooth.max() - smooth.min())
    cv2.imwrite(str(HERE / "verify_random.png"), np.round(smooth * 65535).astype(np.uint16))


if __name__ == "__main__":
    mickey()
    random_bumps()
