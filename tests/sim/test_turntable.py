"""The simulated turntable: truth on the mesh, the stripe where the truth says, the
rotary calibration consistent with it, shadows and occlusion on the thread, the
stage's wrap-around, a full turn, the rig kinds."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import trimesh
from scipy.spatial import cKDTree

from stripescan.devices import DeviceError, Rig, TruthSource
from stripescan.devices.factory import rig_factory
from stripescan.parts import load_part
from stripescan.sim import Faults, SimulatedRig, SimulatedTurntableRig, TurntableGeometry
from stripescan.sim.render import CAMERA_OCCLUDED, LASER_SHADOW, VISIBLE

SHADOW_GEOMETRY = TurntableGeometry(laser_height_mm=90.0, camera_elevation_deg=-10.0)
"""The laser above the thread, the camera below it: the groove under each rib, out of
the laser's reach, faces the camera."""


@pytest.fixture(scope="module")
def rig() -> SimulatedTurntableRig:
    return SimulatedTurntableRig(load_part("vase_thread"), seed=3)


def _distance_to_triangles(points: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """(N,) distance of each point to its nearest triangle, mm (Ericson's closest point
    on a triangle, over the triangles whose centroid lies within 3 mm)."""
    near = cKDTree(tri.mean(axis=1)).query_ball_point(points, r=3.0)
    pi = np.repeat(np.arange(len(points)), [len(n) for n in near])
    ti = np.concatenate([np.asarray(n, dtype=np.int64) for n in near])
    p, a, b, c = points[pi], tri[ti, 0], tri[ti, 1], tri[ti, 2]
    ab, ac, ap = b - a, c - a, p - a
    n = np.cross(ab, ac)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    # Inside the triangle's prism: the plane's distance; else the nearest edge's.
    def inside(u: np.ndarray, v: np.ndarray) -> np.ndarray:
        return np.sum(np.cross(v - u, p - u) * n, axis=1) >= 0
    in_prism = inside(a, b) & inside(b, c) & inside(c, a)
    d_plane = np.abs(np.sum(ap * n, axis=1))

    def seg(u: np.ndarray, v: np.ndarray) -> np.ndarray:
        t = np.clip(np.sum((p - u) * (v - u), axis=1) / np.sum((v - u) ** 2, axis=1), 0, 1)
        return np.linalg.norm(p - (u + t[:, None] * (v - u)), axis=1)
    d = np.where(in_prism, d_plane, np.minimum(np.minimum(seg(a, b), seg(b, c)), seg(c, a)))
    out = np.full(len(points), np.inf)
    np.minimum.at(out, pi, d)
    return out


def test_truth_points_lie_on_the_mesh(rig: SimulatedTurntableRig) -> None:
    part = rig.part
    mesh = trimesh.load(part.mesh_path, force="mesh")
    tri = np.asarray(mesh.vertices)[np.asarray(mesh.faces)]
    tri = tri - np.array([*part.turntable.axis_mm, 0.0])  # the object frame: axis at 0
    pts = []
    for angle in (0.0, 61.2, 180.0, 295.2):
        t = rig.truth(rig.capture(1.0, angle))
        pts.append(t.point_part[t.visible])
    points = np.concatenate(pts)
    assert len(points) > 2000
    d_um = _distance_to_triangles(points, tri) * 1e3
    # Measured: median 0.00 um, 99th percentile 0.01 um, max 0.8 um over 2361 points
    # (the map's values are exact ray hits; bilinear between them cuts a crease's
    # corner by a little).
    assert np.median(d_um) < 0.1
    assert d_um.max() < 5.0


def test_stripe_centroid_sits_on_the_truth_row(rig: SimulatedTurntableRig) -> None:
    frame = rig.capture(0.3, 36.0)
    t = rig.truth(frame)
    vis = t.visible
    clean = vis & np.roll(vis, 4) & np.roll(vis, -4)
    clean &= (t.peak_e < 0.8 * rig.sensor.full_well_e) & (t.peak_e > 500)
    cols = np.nonzero(clean)[0]
    assert cols.size > 300
    r0 = np.rint(t.row[cols]).astype(int)
    offs = np.arange(-10, 11)
    rows = r0[None, :] + offs[:, None]
    vals = frame.image[rows, cols[None, :]].astype(float)
    vals = np.maximum(vals - np.median(frame.image), 0.0)
    centroid = (vals * rows).sum(axis=0) / vals.sum(axis=0)
    err = centroid - t.row[cols]
    # Measured over four angles: median 0.03 px, 95th percentile 0.10 px.
    assert np.median(np.abs(err)) < 0.06
    assert np.percentile(np.abs(err), 95) < 0.2


def test_truth_rows_triangulate_to_the_truth_points(rig: SimulatedTurntableRig) -> None:
    frame = rig.capture(1.0, 123.4)
    t = rig.truth(frame)
    cols = np.nonzero(t.visible)[0]
    cal = rig.calibration
    pts = cal.pixel_to_laser_plane(t.row[cols], cols.astype(float))
    assert np.max(np.linalg.norm(pts - t.point_sensor[cols], axis=1)) < 1e-3
    obj = cal.sensor_to_part(pts, frame.stage_mm)
    assert np.max(np.linalg.norm(obj - t.point_part[cols], axis=1)) < 1e-3
    # The object frame turns with the plate: the points lie at object angle 123.4 deg.
    ang = np.degrees(np.arctan2(obj[:, 1], obj[:, 0]))
    np.testing.assert_allclose(ang, 123.4, atol=1e-6)


def _thread_codes(rig: SimulatedTurntableRig, code: int) -> np.ndarray:
    """Columns with ``code`` whose neighbouring truth points are on the thread (z 6-38)."""
    t = rig.truth(rig.capture(1.0, 0.0))
    z = t.point_sensor[:, 2]
    cols = np.nonzero(t.reason == code)[0]
    idx = np.arange(z.size)
    known = np.isfinite(z)
    z_near = np.interp(cols, idx[known], z[known])
    return cols[(z_near > 6.0) & (z_near < 38.0)]


def test_thread_hides_and_shadows_columns(rig: SimulatedTurntableRig) -> None:
    hidden = _thread_codes(rig, CAMERA_OCCLUDED)
    assert hidden.size >= 5  # the camera, above, cannot see the ribs' undersides
    assert _thread_codes(rig, LASER_SHADOW).size == 0  # the laser, level, reaches them
    low = SimulatedTurntableRig(rig.part, seed=3, geometry=SHADOW_GEOMETRY)
    shadow = _thread_codes(low, LASER_SHADOW)
    assert shadow.size >= 10
    frame = low.capture(1.0, 0.0)
    assert frame.image[:, shadow].max() < 40
    lit = np.nonzero(low.truth(frame).reason == VISIBLE)[0]
    assert np.median(frame.image[:, lit].max(axis=0)) > 100


def test_frames_are_deterministic_per_seed() -> None:
    part = load_part("vase_thread")
    a, b, c = (SimulatedTurntableRig(part, seed=s) for s in (5, 5, 6))
    fa, fb, fc = (r.capture(1.0, 90.0) for r in (a, b, c))
    assert np.array_equal(fa.image, fb.image)
    assert not np.array_equal(fa.image, fc.image)
    np.testing.assert_array_equal(a.truth(fa).row, c.truth(fc).row)


def test_turntable_stage_wraps_and_keeps_its_clock() -> None:
    part = load_part("vase_thread")
    rig = SimulatedTurntableRig(part)
    stage = rig.stage
    assert stage.limits_mm == (0.0, 360.0)
    f1 = rig.capture(1.0, 350.0)
    assert f1.stage_mm == pytest.approx(350.0)
    f2 = rig.capture(1.0, 365.4)  # 15.4 deg on, through 0
    assert f2.stage_mm == pytest.approx(5.4)
    assert f2.timestamp_s - f1.timestamp_s == pytest.approx(15.4 / stage.speed_mm_s)
    assert rig.capture(1.0, -90.0).stage_mm == pytest.approx(270.0)
    assert stage.move_to(720.0) == pytest.approx(90.0)  # 270 -> 0 the shortest way
    assert stage.position_mm == 0.0
    with pytest.raises(DeviceError, match="not finite"):
        stage.move_to(float("nan"))
    stalling = SimulatedTurntableRig(part, faults=Faults(stage_stall_at_mm=200.0))
    assert stalling.capture(1.0, 198.0).stage_mm == pytest.approx(198.0)
    with pytest.raises(DeviceError, match="stalled at 200"):
        stalling.capture(1.0, 201.6)
    assert stalling.stage.position_mm == 200.0


def test_a_full_turn_shows_the_part_in_every_frame(rig: SimulatedTurntableRig) -> None:
    lit = []
    for k in range(200):
        frame = rig.capture(1.0, 1.8 * k)
        lit.append(int((frame.image.max(axis=0) > 100).sum()))
    assert min(lit) > 400, min(lit)


def test_rig_kinds_make_the_turntable_for_turntable_parts() -> None:
    vase = load_part("vase_thread")
    with rig_factory("simulated")(vase, 0, None) as r:
        assert isinstance(r, SimulatedTurntableRig) and isinstance(r, Rig | TruthSource)
        assert r.describe().kind == "simulated_turntable"
        assert r.calibration.motion == "rotary"
    with rig_factory("simulated")(dataclasses.replace(vase, turntable=None), 0, None) as r:
        assert type(r) is SimulatedRig and r.calibration.motion == "linear"
    mickey = load_part("mickey_mouse")
    with rig_factory("simulated_turntable")(mickey, 0, None) as r:
        assert isinstance(r, SimulatedTurntableRig)
        assert r.truth(r.capture(1.0, 0.0)).visible.sum() > 100
    with pytest.raises(DeviceError, match="the turntable needs a mesh part"):
        rig_factory("simulated_turntable")(load_part("sphere"), 0, None)
