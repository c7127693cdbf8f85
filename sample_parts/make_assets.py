"""Regenerate the sample parts' geometry files (run from anywhere; deterministic).

- mickey_mouse.stl: a head and two ears (sphere caps) on a base plate, as
  overlapping closed shells (the loader keeps the top surface; no union needed).
- verify_random.png: a 16-bit height map of smooth random bumps (seed 7).
- vase_thread.stl: a solid vase, 60 mm tall, with a helical thread on its body, a
  neck narrower than the body and a lip (overhangs: the thread's underside, the
  lip's); one closed surface (a (theta, z) grid of the radius and two flat caps),
  its axis at (0, 25) mm, the footprint's centre.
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


def vase_radius(theta: np.ndarray, z: np.ndarray) -> np.ndarray:
    """The vase's radius (mm) at angle ``theta`` (rad) and height ``z`` (mm)."""
    body = np.interp(z, [0.0, 2.0, 10.0, 22.0, 34.0, 44.0, 50.0, 54.5, 55.0, 60.0],
                     [15.0, 17.0, 19.0, 20.0, 18.0, 12.5, 11.0, 12.0, 15.0, 15.0])
    # A buttress thread, pitch 7 mm, 2.2 mm deep, right-handed: its underside rises in
    # 0.21 mm (an overhang facing down: the laser, from 40 mm up, leaves the groove
    # under it in shadow on the lower turns), its top flank falls over 2.66 mm.
    phase = ((z - 7.0 * theta / (2 * np.pi)) / 7.0) % 1.0
    rib = np.interp(phase, [0.0, 0.03, 0.30, 0.68, 1.0], [0.0, 2.2, 2.2, 0.0, 0.0])
    fade = np.clip((z - 6.0) / 3.0, 0.0, 1.0) * np.clip((38.0 - z) / 3.0, 0.0, 1.0)
    return body + rib * fade


def vase() -> None:
    # Rows every 0.2 mm over the thread, 0.5 mm elsewhere; 128 columns (the STL < 3 MB).
    n_t, height = 128, 60.0
    theta = np.arange(n_t) * 2 * np.pi / n_t
    zs = np.concatenate([np.arange(0.0, 5.0, 0.5), np.arange(5.0, 39.0, 0.2),
                         np.arange(39.0, height + 1e-9, 0.5)])
    T, Z = np.meshgrid(theta, zs)
    R = vase_radius(T, Z)
    ring = np.stack([R * np.cos(T), R * np.sin(T), Z], axis=-1).reshape(-1, 3)
    verts = np.vstack([ring, [[0.0, 0.0, 0.0], [0.0, 0.0, height]]])
    bottom, top = len(ring), len(ring) + 1
    i, j = np.meshgrid(np.arange(len(zs) - 1), np.arange(n_t), indexing="ij")
    a, b = i * n_t + j, i * n_t + (j + 1) % n_t
    c, d = a + n_t, b + n_t
    faces = [np.stack([a, b, d], -1).reshape(-1, 3), np.stack([a, d, c], -1).reshape(-1, 3)]
    jr = np.arange(n_t)
    faces.append(np.stack([np.full(n_t, bottom), (jr + 1) % n_t, jr], -1))
    last = (len(zs) - 1) * n_t
    faces.append(np.stack([np.full(n_t, top), last + jr, last + (jr + 1) % n_t], -1))
    mesh = trimesh.Trimesh(verts + [0.0, 25.0, 0.0], np.vstack(faces), process=False)
    assert mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0
    mesh.export(HERE / "vase_thread.stl")


def random_bumps() -> None:
    rng = np.random.default_rng(7)
    noise = rng.standard_normal((50 * 4 + 1, 100 * 4 + 1))
    smooth = cv2.GaussianBlur(noise, (0, 0), sigmaX=9.0)
    smooth = (smooth - smooth.min()) / (smooth.max() - smooth.min())
    cv2.imwrite(str(HERE / "verify_random.png"), np.round(smooth * 65535).astype(np.uint16))


if __name__ == "__main__":
    mickey()
    random_bumps()
    vase()
