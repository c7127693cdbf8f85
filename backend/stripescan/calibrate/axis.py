"""The turntable's axis from board poses at known plate angles.

A board standing still on the plate, seen at plate angles ``a_v``, has the camera-frame
pose ``T_cb(a) = T_ct Rz(-a) T_ob`` (:mod:`stripescan.geometry.turntable`: an object
point ``X_o`` is at ``Rz(-a) X_o`` in the turntable frame ``t``; ``T_ob`` is the board's
pose on the plate, at 0 deg, one per placement).

Two fits, both on the views' chessboard corners:

- :func:`circle_axis` (as Horus and FabScanPi do, on every corner rather than the
  board origin alone): each corner of a placement traces a circle about the axis; the
  axis direction is the common normal of the circles' planes (the least eigenvector
  of their pooled scatter), its sign set by the sense of rotation, and a point on it
  the mean of the circles' centres (algebraic circle fits in those planes).
- :func:`joint_axis`: least squares (``scipy.optimize.least_squares``) over the axis
  (direction and point: 4 parameters) and each placement's board-on-plate pose (6),
  the residual every corner's reprojection in every turntable view, px, started from
  the circle fit.

:func:`turntable_frame` fixes what the board poses cannot: the turntable frame's
x axis (along the laser plane's line on the plate, toward the camera's side; without a
laser plane, toward the camera) and its origin (on the axis, the board origin's height
below the board origins).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import numpy.typing as npt
from scipy.optimize import least_squares

from stripescan.geometry.turntable import Turntable

FloatArray = npt.NDArray[np.float64]


def rz(angle_deg: float) -> FloatArray:
    """(3, 3) rotation by ``angle_deg`` about z."""
    a = np.radians(angle_deg)
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _unit(v: FloatArray) -> FloatArray:
    return np.asarray(v / np.linalg.norm(v), dtype=np.float64)


def _perpendicular(n: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Two unit vectors completing ``n`` to a right-handed basis (u, w, n)."""
    seed = np.eye(3)[int(np.argmin(np.abs(n)))]
    u = _unit(np.cross(n, seed))
    return u, np.cross(n, u)


@dataclass(frozen=True)
class Poses:
    """The turntable views' board poses and what the fits need.

    Attributes:
        R: (V, 3, 3) board -> camera rotations (each view's own solvePnP).
        t: (V, 3) board origins in the camera frame, mm.
        angles_deg: (V,) plate angles.
        group: (V,) int placement index of each view, 0 .. G-1.
        obj: (N, 3) inner corners in the board frame, mm.
        corners_px: (V, N, 2) pixel (col, row) corners found.
        K: (3, 3) camera matrix; dist: OpenCV distortion.
    """

    R: FloatArray
    t: FloatArray
    angles_deg: FloatArray
    group: npt.NDArray[np.int64]
    obj: FloatArray
    corners_px: FloatArray
    K: FloatArray
    dist: FloatArray

    def corners_c(self) -> FloatArray:
        """(V, N, 3) the corners in the camera frame by each view's own pose, mm."""
        return np.einsum("vij,nj->vni", self.R, self.obj) + self.t[:, None, :]


@dataclass(frozen=True)
class AxisFit:
    """An axis in the camera frame and the boards' poses on the plate.

    Attributes:
        direction_c: (3,) unit axis direction (up: the plate turns by ``-a`` about it).
        point_c: (3,) a point on the axis, mm.
        board_on_plate: per placement, (R_ob (3, 3), t_ob (3,) mm) in a turntable frame
            with this axis and point (x axis arbitrary until :func:`turntable_frame`).
        R_ct: (3, 3) that frame's axes in the camera frame.
        view_rms_px: (V,) RMS reprojection error of each view's corners, px.
        view_rms_mm: (V,) RMS distance of each view's corners by the axis model from
            those by the view's own pose, mm.
    """

    direction_c: FloatArray
    point_c: FloatArray
    board_on_plate: tuple[tuple[FloatArray, FloatArray], ...]
    R_ct: FloatArray
    view_rms_px: FloatArray
    view_rms_mm: FloatArray

    @property
    def rms_px(self) -> float:
        return float(np.sqrt(np.mean(self.view_rms_px**2)))

    @property
    def rms_mm(self) -> float:
        return float(np.sqrt(np.mean(self.view_rms_mm**2)))


def _circle_2d(xy: FloatArray) -> FloatArray:
    """(2,) centre of the least-squares (algebraic) circle through (M, 2) points."""
    A = np.column_stack([xy, np.ones(xy.shape[0])])
    b = -(xy**2).sum(axis=1)
    sol, *_ = np.linalg.lstsq(A, b, rcond=None)
    return np.asarray(-sol[:2] / 2.0, dtype=np.float64)


def circle_axis(poses: Poses) -> tuple[FloatArray, FloatArray]:
    """The axis from the circles of every corner: ((3,) unit direction, (3,) point), mm.

    Raises:
        ValueError: no placement has three views (no circle to fit).
    """
    X = poses.corners_c()
    tracks = [X[poses.group == g] for g in np.unique(poses.group)]
    tracks = [tr for tr in tracks if tr.shape[0] >= 3]
    if not tracks:
        raise ValueError("no placement has three turntable views: no circle to fit")
    centred = np.concatenate([(tr - tr.mean(axis=0)).reshape(-1, 3) for tr in tracks])
    n = np.linalg.svd(centred, full_matrices=False)[2][2]
    # The sense: as the angle grows, each corner turns by -a about the axis (clockwise
    # seen from its tip): consecutive offsets' cross products point along -n.
    sense = 0.0
    for g in np.unique(poses.group):
        order = np.argsort(poses.angles_deg[poses.group == g])
        tr = X[poses.group == g][order]
        q = tr - tr.mean(axis=0)
        da = np.diff(poses.angles_deg[poses.group == g][order])
        sense += float(np.sum(np.cross(q[:-1], q[1:]) @ n * np.sign(da)[:, None]))
    n = -n if sense > 0 else n
    u, w = _perpendicular(n)
    centres = []
    for tr in tracks:
        for j in range(tr.shape[1]):
            p = tr[:, j]
            m = p.mean(axis=0)
            c2 = _circle_2d(np.column_stack([(p - m) @ u, (p - m) @ w]))
            centres.append(m + c2[0] * u + c2[1] * w)
    point = np.mean(centres, axis=0)
    return n, np.asarray(point, dtype=np.float64)


def _frame(n: FloatArray, u0: FloatArray) -> FloatArray:
    """(3, 3) axes (x, y, z) with z = n and x the part of u0 normal to it."""
    x = _unit(u0 - (u0 @ n) * n)
    return np.column_stack([x, np.cross(n, x), n])


def _model(params: FloatArray, n0: FloatArray, c0: FloatArray, groups: int
           ) -> tuple[FloatArray, FloatArray, list[tuple[FloatArray, FloatArray]]]:
    u0, w0 = _perpendicular(n0)
    n = _unit(n0 + params[0] * u0 + params[1] * w0)
    point = c0 + params[2] * u0 + params[3] * w0
    R_ct = _frame(n, u0)
    plates = []
    for g in range(groups):
        rvec, tvec = params[4 + 6 * g:7 + 6 * g], params[7 + 6 * g:10 + 6 * g]
        R_ob, _ = cv2.Rodrigues(rvec)
        plates.append((np.asarray(R_ob, dtype=np.float64), np.asarray(tvec, dtype=np.float64)))
    return R_ct, point, plates


def _view_pose(R_ct: FloatArray, point: FloatArray, plate: tuple[FloatArray, FloatArray],
               angle_deg: float) -> tuple[FloatArray, FloatArray]:
    """Board -> camera (R, t) at a plate angle: T_ct Rz(-a) T_ob."""
    R_ob, t_ob = plate
    Rz = rz(-angle_deg)
    return R_ct @ Rz @ R_ob, R_ct @ Rz @ t_ob + point


def _initial_plates(poses: Poses, R_ct: FloatArray, point: FloatArray) -> list[FloatArray]:
    """Each placement's board-on-plate pose from its first view, as (6,) rvec, tvec."""
    out = []
    for g in range(int(poses.group.max()) + 1):
        v = int(np.flatnonzero(poses.group == g)[0])
        Rz = rz(poses.angles_deg[v])
        R_ob = Rz @ R_ct.T @ poses.R[v]
        t_ob = Rz @ R_ct.T @ (poses.t[v] - point)
        rvec, _ = cv2.Rodrigues(R_ob)
        out.append(np.concatenate([rvec.ravel(), t_ob]))
    return out


def _residuals(poses: Poses, R_ct: FloatArray, point: FloatArray,
               plates: list[tuple[FloatArray, FloatArray]]) -> tuple[FloatArray, FloatArray]:
    """(V, N, 2) reprojection residuals, px, and (V, N, 3) model corners, camera frame."""
    res = np.empty(poses.corners_px.shape)
    model = np.empty(poses.corners_c().shape)
    for v, angle in enumerate(poses.angles_deg):
        R, t = _view_pose(R_ct, point, plates[int(poses.group[v])], float(angle))
        rvec, _ = cv2.Rodrigues(R)
        px, _ = cv2.projectPoints(poses.obj, rvec, t, poses.K, poses.dist)
        res[v] = px.reshape(-1, 2) - poses.corners_px[v]
        model[v] = poses.obj @ R.T + t
    return res, model


def joint_axis(poses: Poses, start: tuple[FloatArray, FloatArray] | None = None) -> AxisFit:
    """The axis and the boards' poses on the plate by least squares over every corner's
    reprojection (started from ``start``, else :func:`circle_axis`)."""
    n0, c0 = start if start is not None else circle_axis(poses)
    groups = int(poses.group.max()) + 1
    u0, _ = _perpendicular(n0)
    x0 = np.concatenate([np.zeros(4), *_initial_plates(poses, _frame(n0, u0), c0)])

    def fun(params: FloatArray) -> FloatArray:
        R_ct, point, plates = _model(params, n0, c0, groups)
        return _residuals(poses, R_ct, point, plates)[0].ravel()

    sol = least_squares(fun, x0, method="lm", x_scale="jac")
    R_ct, point, plates = _model(sol.x, n0, c0, groups)
    res, model = _residuals(poses, R_ct, point, plates)
    rms_px = np.sqrt(np.mean(np.sum(res**2, axis=2), axis=1))
    rms_mm = np.sqrt(np.mean(np.sum((model - poses.corners_c())**2, axis=2), axis=1))
    return AxisFit(direction_c=R_ct[:, 2], point_c=point, board_on_plate=tuple(plates),
                   R_ct=R_ct, view_rms_px=rms_px, view_rms_mm=rms_mm)


def circle_fit(poses: Poses) -> AxisFit:
    """:func:`circle_axis` as an :class:`AxisFit`: each placement's board on the plate
    the mean of its views' poses brought back to 0 deg; residuals as the joint fit's."""
    n, c = circle_axis(poses)
    R_ct = _frame(n, _perpendicular(n)[0])
    plates = []
    for g in range(int(poses.group.max()) + 1):
        views = np.flatnonzero(poses.group == g)
        Rs = [rz(poses.angles_deg[v]) @ R_ct.T @ poses.R[v] for v in views]
        ts = [rz(poses.angles_deg[v]) @ R_ct.T @ (poses.t[v] - c) for v in views]
        U, _, Vt = np.linalg.svd(np.mean(Rs, axis=0))
        plates.append((U @ np.diag([1.0, 1.0, np.linalg.det(U @ Vt)]) @ Vt,
                       np.mean(ts, axis=0)))
    res, model = _residuals(poses, R_ct, c, plates)
    return AxisFit(direction_c=n, point_c=c, board_on_plate=tuple(plates), R_ct=R_ct,
                   view_rms_px=np.sqrt(np.mean(np.sum(res**2, axis=2), axis=1)),
                   view_rms_mm=np.sqrt(np.mean(np.sum((model - poses.corners_c())**2,
                                                      axis=2), axis=1)))


def turntable_frame(fit: AxisFit, *, board_origin_height_mm: float,
                    laser_plane_c: tuple[FloatArray, float] | None) -> tuple[
                        Turntable, tuple[tuple[FloatArray, FloatArray], ...]]:
    """The turntable frame of an axis fit, and the boards' poses on the plate in it.

    z: the axis (up); x: along the laser plane's line on the plate (``n_l x z``), its
    sign so that the camera centre has x > 0 (without a laser plane: toward the camera
    centre); origin: on the axis, ``board_origin_height_mm`` below the placements' mean
    board-origin height.

    Raises:
        ValueError: the laser plane is (nearly) perpendicular to the axis.
    """
    n = fit.direction_c
    if laser_plane_c is not None:
        cross = np.cross(np.asarray(laser_plane_c[0], dtype=np.float64), n)
        if np.linalg.norm(cross) < np.sin(np.radians(5.0)):
            raise ValueError("the laser plane is within 5 deg of the plate's plane; it must "
                             "hold (nearly) the turntable's axis")
        x = _unit(cross)
    else:
        x = -fit.point_c - ((-fit.point_c) @ n) * n
        x = _unit(x)
    if x @ fit.point_c > 0:  # the camera centre (X_c = 0) on the +x side
        x = -x
    R_ct = np.column_stack([x, np.cross(n, x), n])
    heights = [float((fit.R_ct @ t_ob) @ n) for _, t_ob in fit.board_on_plate]
    origin = fit.point_c + (float(np.mean(heights)) - board_origin_height_mm) * n
    plates = []
    for R_ob, t_ob in fit.board_on_plate:  # the board's pose at 0 deg, in the new frame
        R_cb, t_cb = _view_pose(fit.R_ct, fit.point_c, (R_ob, t_ob), 0.0)
        plates.append((R_ct.T @ R_cb, R_ct.T @ (t_cb - origin)))
    table = Turntable(R_camera_turntable=tuple(
        (float(r[0]), float(r[1]), float(r[2])) for r in R_ct),
        t_camera_turntable_mm=(float(origin[0]), float(origin[1]), float(origin[2])))
    return table, tuple(plates)
