"""The pipe's end point and its gravity-aligned frames `end`, `pipe`, `grasp` (docs/frames.md).

The terminal (the pipe's end in the image) back-projects to a plane through the camera centre
that supports the end cap: it touches the cap's rim, with the pipe on its positive side. The
axis crosses that plane r tan(phi) beyond the cap centre (phi: angle between the plane normal
and the axis), so the cap centre is the crossing moved r tan(phi) into the pipe.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from pipevision.errors import ArgumentError, DegenerateGeometry, check_positive
from pipevision.pipe_spec import PIPE_LENGTH_M
from pipevision.transforms import R_from_rpy, frame_from_axis_and_gravity, make_T
from pipevision.vision.pose.cylinder import Axis
from pipevision.vision.pose.end_kernel import along_cov, end_crossing


@dataclass(frozen=True)
class PipeFrameConfig:
    """Pipe geometry and the grasp offset."""

    length_m: float = PIPE_LENGTH_M  # pipe length L [m]: `pipe` is L/2 from the seen terminal
    grasp_xyz_m: tuple[float, float, float] = (0.0, 0.0, 0.0)  # grasp origin in `pipe` [m]
    grasp_rpy_rad: tuple[float, float, float] = (0.0, 0.0, 0.0)  # R = Rz(y) Ry(p) Rx(r) [rad]
    end_sigma_rad: float = 2e-3  # terminal plane normal noise [rad] (short lines: ~2 px / f)
    max_end_incidence_rad: float = 1.22  # reject a terminal plane this close to the axis (70 deg)
    min_gravity_angle_rad: float = 0.05  # gravity closer to the axis leaves the roll undefined

    def __post_init__(self) -> None:
        """Check the pipe length."""
        check_positive("PipeFrameConfig.length_m", self.length_m, " (the pipe length [m])")

    @property
    def T_pipe_grasp(self) -> np.ndarray:
        """(4, 4) grasp pose in `pipe`."""
        return make_T(R_from_rpy(self.grasp_rpy_rad), self.grasp_xyz_m)


@dataclass(frozen=True)
class EndPoint:
    """The seen terminal: the end cap's centre on the axis, in `cam`."""

    point: np.ndarray  # (3,) end-cap centre [m]
    cov: np.ndarray  # (3, 3) its covariance [m^2] (axis covariance + terminal plane noise)
    sigma_along: float  # its standard deviation along the axis [m]
    direction: np.ndarray  # (3,) unit axis direction from the terminal into the pipe
    crossing: np.ndarray  # (3,) where the axis crosses the terminal plane [m]
    incidence_rad: float  # angle between the terminal plane normal and the axis [rad]
    terminal_plane: np.ndarray  # (4,) the plane used, normalised
    var_terminal: float  # variance along the axis due to the terminal plane's noise [m^2]


@dataclass(frozen=True)
class PipeFrames:
    """Poses of `end`, `pipe` and `grasp` in `cam`; None where not observable (see `reason`)."""

    T_cam_end: np.ndarray | None  # (4, 4)
    T_cam_pipe: np.ndarray | None  # (4, 4)
    T_cam_grasp: np.ndarray | None  # (4, 4)
    cov_p_end: np.ndarray | None  # (3, 3) covariance of the `end` origin [m^2]
    cov_p_pipe: np.ndarray | None  # (3, 3) covariance of the `pipe` origin [m^2]
    cov_p_grasp: np.ndarray | None  # (3, 3) of the `grasp` origin (its offset along x only)
    reason: str  # "ok", or why the poses are None


def terminal_plane(
    end_centre: npt.ArrayLike, into_dir: npt.ArrayLike, radius: float, camera_centre: npt.ArrayLike
) -> np.ndarray:
    """The exact (4,) terminal plane of a pipe end seen from a camera centre (for tests, truth).

    The plane through `camera_centre` that supports the end cap (centre `end_centre`, the pipe
    along `into_dir` from it) and contains the direction across the pipe (normal in the plane of
    the axis and the line of sight), with the pipe on its positive side.
    """
    E = np.asarray(end_centre, float).reshape(3)
    x = np.asarray(into_dir, float).reshape(3)
    x = x / np.linalg.norm(x)
    c = np.asarray(camera_centre, float).reshape(3)
    v = E - c
    h = float(v @ x)
    w = v - h * x
    D = float(np.linalg.norm(w))
    if D <= radius:
        raise DegenerateGeometry(
            "the camera looks into the pipe along its axis: no supporting plane"
        )
    e = w / D
    # m = cos(psi) x + sin(psi) e with m . (E - c) = r |sin(psi)| and m . x > 0.
    psi = np.arctan(-h / (D - radius)) if h <= 0 else np.arctan(-h / (D + radius))
    m = np.cos(psi) * x + np.sin(psi) * e
    return np.append(m, -m @ c)


def end_point(
    axis: Axis,
    terminal_plane: npt.ArrayLike,
    *,
    centre: npt.ArrayLike | None = None,
    sigma_rad: float = 2e-3,
    normal_cov: npt.ArrayLike | None = None,
    max_incidence_rad: float = 1.22,
    rim_correction: bool = True,
) -> EndPoint | None:
    """The end-cap centre: the axis crossing the terminal plane, moved onto the cap centre.

    Args:
        axis: the fitted axis (`cam`).
        terminal_plane: (4,) [m; delta] in `cam`, pipe on its positive side.
        centre: (3,) the plane's camera centre in `cam` [m] (its noise pivot); default origin.
        sigma_rad: standard deviation of the terminal plane's normal [rad] (isotropic).
        normal_cov: (3, 3) the terminal plane normal's own covariance [rad^2] (from its line's
            fit, `plane_noise.plane_normal_cov`), in place of `sigma_rad`.
        max_incidence_rad: None is returned when the plane normal is farther than this from
            the axis (the plane near parallel to the axis: the crossing is ill-defined).
        rim_correction: move the crossing r tan(phi) into the pipe (the plane touches the rim).

    Returns:
        The EndPoint, or None when the plane is near parallel to the axis.
    """
    pl = np.asarray(terminal_plane, float).reshape(4)
    norm = math.sqrt(pl[0] ** 2 + pl[1] ** 2 + pl[2] ** 2)
    if not (math.isfinite(pl[0] + pl[1] + pl[2] + pl[3]) and norm > 0):
        raise ArgumentError(f"terminal_plane must be a finite (4,) plane, got {pl}")
    pl = pl / norm
    c0 = _ORIGIN if centre is None else np.ascontiguousarray(centre, dtype=float).reshape(3)
    use_cov = normal_cov is not None
    ncov = _NO_COV if normal_cov is None else np.ascontiguousarray(normal_cov, dtype=float)
    p, u, cov6 = _axis_arrays(axis)
    ok, E, X, x, incidence, var_plane, cov = end_crossing(
        pl, c0, p, u, float(axis.radius), cov6, ncov.reshape(3, 3), use_cov, float(sigma_rad),
        float(max_incidence_rad), bool(rim_correction),
    )  # fmt: skip
    if not ok:
        return None
    return EndPoint(
        point=E,
        cov=cov,
        sigma_along=math.sqrt(u @ cov @ u),
        direction=x,
        crossing=X,
        incidence_rad=incidence,
        terminal_plane=pl,
        var_terminal=var_plane,
    )


_ORIGIN = np.zeros(3)
_NO_COV = np.zeros((3, 3))


def fuse_crossings(axis: Axis, group: list[EndPoint], gate_sigma: float = 3.0) -> EndPoint:
    """One end from the crossings of its terminal planes with the axis (one cluster).

    Fused along the axis by the terminal planes' inverse variance (the axis' part of their
    variance is common to all); the best-determined one's other terms kept. When they disagree
    by more than `gate_sigma` (RMS, in their sigmas: a terminal on a wrong edge a few cm off,
    which the clustering cannot tell apart) the fused variance along the axis is scaled by
    their chi2 / dof (Birge).
    """
    if len(group) == 1:
        return group[0]
    W = np.array([1.0 / max(e.var_terminal, 1e-18) for e in group])
    P = np.array([e.point for e in group])
    p = (W[:, None] * P).sum(axis=0) / W.sum()
    strongest = group[int(np.argmax(W))]
    var_t = 1.0 / float(W.sum())
    birge = float(W @ (((P - p) @ axis.direction) ** 2)) / (len(group) - 1)
    if birge > gate_sigma**2:
        var_t *= birge
    u = strongest.direction
    cov = strongest.cov - (strongest.var_terminal - var_t) * np.outer(u, u)
    return EndPoint(
        p, cov, float(np.sqrt(u @ cov @ u)), u, strongest.crossing, strongest.incidence_rad,
        strongest.terminal_plane, var_t,
    )  # fmt: skip


def _axis_arrays(axis: Axis) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The axis' point, direction and (6, 6) covariance as the kernels take them."""
    c = np.ascontiguousarray
    return c(axis.point, dtype=float), c(axis.direction, dtype=float), c(axis.cov, dtype=float)


def pipe_frames(
    axis: Axis,
    end: EndPoint | None,
    gravity_cam: npt.ArrayLike | None,
    length: float,
    T_pipe_grasp: npt.ArrayLike | None = None,
    *,
    min_gravity_angle_rad: float = 0.05,
) -> PipeFrames:
    """The gravity-aligned frames `end`, `pipe`, `grasp` in `cam` (docs/frames.md).

    x from the terminal into the pipe; z = gravity made orthogonal to x; y = z cross x. `pipe`
    is `end` moved L/2 along x; `grasp` is `pipe` @ T_pipe_grasp.

    Args:
        axis: the fitted axis.
        end: the seen terminal, or None.
        gravity_cam: (3,) gravity direction in `cam` (any norm > 0), or None.
        length: pipe length L [m].
        T_pipe_grasp: (4, 4) grasp pose in `pipe`; default identity.
        min_gravity_angle_rad: gravity within this angle of the axis leaves the roll undefined.

    Returns:
        PipeFrames; its poses are None, with the reason, when there is no end or no gravity.
    """
    if end is None:
        return _none("no terminal seen: the origin (and x's sign) along the axis is not observable")
    if gravity_cam is None:
        return _none("no gravity: the roll about the axis is not observable from contours")
    g = np.asarray(gravity_cam, float).reshape(3)
    if not np.isfinite(g).all() or np.linalg.norm(g) == 0:
        raise ArgumentError(f"gravity_cam must be a finite non-zero (3,) vector, got {g}")
    g = g / np.linalg.norm(g)
    if np.linalg.norm(np.cross(g, end.direction)) < np.sin(min_gravity_angle_rad):
        return _none("gravity is near parallel to the axis: the roll is not observable")
    T_pg = np.eye(4) if T_pipe_grasp is None else np.asarray(T_pipe_grasp, float)
    R = frame_from_axis_and_gravity(end.direction, g)
    T_cam_end = make_T(R, end.point)
    T_cam_pipe = make_T(R, end.point + 0.5 * length * end.direction)
    h_grasp = 0.5 * length + float(T_pg[0, 3])
    return PipeFrames(
        T_cam_end=T_cam_end,
        T_cam_pipe=T_cam_pipe,
        T_cam_grasp=T_cam_pipe @ T_pg,
        cov_p_end=end.cov,
        cov_p_pipe=point_cov(axis, end, 0.5 * length),
        cov_p_grasp=point_cov(axis, end, h_grasp),
        reason="ok",
    )


def along_axis(axis: Axis, end: EndPoint, h: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The axis point h [m] from the end centre into the pipe, as a tracker measurement.

    Returns:
        (p (3,) [m], x (3,) unit direction into the pipe, cov (6, 6) of [p; x]) in `cam`:
        the axis covariance propagated through the terminal crossing, plus the terminal plane's
        noise along the axis (the rim correction's own sensitivity, O(r dphi), is neglected).
    """
    p, u, cov6 = _axis_arrays(axis)
    m = np.ascontiguousarray(end.terminal_plane[:3], dtype=float)
    sign = float(np.sign(end.direction @ u))
    X = np.ascontiguousarray(end.crossing, dtype=float)
    cov = along_cov(p, u, m, X, sign, float(h), cov6, float(end.var_terminal))
    return end.point + h * end.direction, end.direction.copy(), cov


def point_cov(axis: Axis, end: EndPoint, h: float) -> np.ndarray:
    """(3, 3) covariance [m^2] of the axis point h [m] from the end centre into the pipe."""
    return along_axis(axis, end, h)[2][:3, :3]


def _none(reason: str) -> PipeFrames:
    return PipeFrames(None, None, None, None, None, None, reason)


def pose_covariance(
    axis: Axis, end: EndPoint, h: float, R_cam_frame: np.ndarray, roll_sigma_rad: float
) -> np.ndarray:
    """(6, 6) covariance of a pipe-frame pose h [m] from the end, in `cam`: [position; rotation].

    The rotation part is of a small rotation vector in `cam` (ROS PoseWithCovariance order).
    The direction's uncertainty gives the pitch and yaw (rotations about the frame's z and y,
    since x' = x + dtheta_z y - dtheta_y z); the roll about x comes from gravity, with
    `roll_sigma_rad` (the IMU's tilt error), independent of the rest.
    """
    _, _, cov6 = along_axis(axis, end, h)  # over [p; x] in `cam`
    y, z = R_cam_frame[:, 1], R_cam_frame[:, 2]
    # [p; theta_frame] = J [p; x]: theta_y = -z . dx, theta_z = y . dx.
    J = np.zeros((6, 6))
    J[:3, :3] = np.eye(3)
    J[4, 3:] = -z
    J[5, 3:] = y
    C = J @ cov6 @ J.T
    C[3, 3] = roll_sigma_rad**2
    B = np.eye(6)
    B[3:, 3:] = R_cam_frame  # frame-axes rotation vector -> `cam` axes
    C = B @ C @ B.T
    return 0.5 * (C + C.T)
