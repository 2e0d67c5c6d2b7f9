"""The Cramér-Rao bound on a pipe's axis and end from its image edges (DESIGN.md section 8).

Edge model: across a line, the image is a step of contrast A [grey level] blurred by a
Gaussian of sigma_b [px], sampled on the pixel grid with white noise sigma_n [grey level].
The Fisher information on the edge's position from the pixels of a unit length of line is
sum_x (A phi(x / sigma_b) / sigma_b)^2 / sigma_n^2 = A^2 / (2 sqrt(pi) sigma_b sigma_n^2), so
one pixel of line localises the edge with the variance v = 2 sqrt(pi) sigma_b sigma_n^2 / A^2
[px^2]; several channels add their information (A^2 / sigma_n^2 summed). A line of length L
[px] then has an offset variance v / L (at its middle) and an angle variance 12 v / L^3,
independent: a `LineNoise` with n_eff = L samples of scale sqrt(v).

These lines go through the estimator's own Jacobians: the plane normal's covariance
(`plane_noise.plane_normal_cov`), the axis fit's whitened offset and tilt residuals
(`cylinder._whitened`, `_jacobian`) at the true axis, whose Fisher information H gives the
bound H^-1 on the axis; the terminal planes' crossing with it (`pipe_frame.end_point`) that on
the end along the axis. With Gaussian noise and the estimator's linearisation this is the bound
of any unbiased estimator using those edges.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from pipevision.vision.pose.axis_basis import axis_covariance, perpendicular_basis
from pipevision.vision.pose.cylinder import Axis, _jacobian, _whitened, plane_from_line
from pipevision.vision.pose.pipe_frame import end_point
from pipevision.vision.pose.plane_noise import LineNoise, plane_normal_cov


@dataclass(frozen=True)
class EdgeLine:
    """One true edge line of one image, with its edge model (module docstring)."""

    line: np.ndarray  # (3,) the true line in the camera's undistorted pixels (a^2 + b^2 = 1)
    centroid: np.ndarray  # (2,) middle of its visible part [px]
    length_px: float  # its visible length L [px]
    snr: float  # A / sigma_n [1] (channels combined: sqrt(sum A_c^2 / sigma_c^2))
    blur_px: float  # Gaussian sigma_b of the edge [px] (PSF, scatter, pixel box)
    K: np.ndarray  # (3, 3) the camera's intrinsic matrix
    T_cam_camX: np.ndarray  # (4, 4) the camera's pose in `cam`


@dataclass(frozen=True)
class Bound:
    """The bound: covariances of the estimator's outputs no unbiased estimator beats."""

    axis: Axis  # the true axis, its `cov` the bound on [point; direction] (rank 4)
    var_end_along: float | None  # bound on the end along the axis [m^2]; None: no terminal


def edge_variance_px2(snr: float, blur_px: float) -> float:
    """Variance [px^2] of an edge's position from one pixel of its length: 2 sqrt(pi) sb / snr^2."""
    return 2.0 * math.sqrt(math.pi) * blur_px / snr**2


def edge_noise(edge: EdgeLine) -> LineNoise:
    """The `LineNoise` of an ideal fit to the whole visible edge (module docstring)."""
    v = edge_variance_px2(edge.snr, edge.blur_px)
    L = max(edge.length_px, 1.0)
    return LineNoise(
        sigma_px=math.sqrt(v),
        n_points=int(round(L)),
        n_eff=L,
        centroid=np.asarray(edge.centroid, float),
        sigma_offset_px=math.sqrt(v / L),
        sigma_angle_rad=math.sqrt(12.0 * v / L**3),
    )


def edge_plane(edge: EdgeLine) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(plane (4,), its normal's covariance (3, 3), pivot (3,)) in `cam` of an edge line."""
    T = np.asarray(edge.T_cam_camX, float)
    plane = plane_from_line(edge.line, edge.K, T)
    return plane, plane_normal_cov(edge.line, edge.K, edge_noise(edge), T[:3, :3]), T[:3, 3]


def axis_bound(
    limbs: list[EdgeLine],
    axis_point: npt.ArrayLike,
    axis_dir: npt.ArrayLike,
    radius: float,
    terminals: list[EdgeLine] | None = None,
) -> Bound:
    """The bound on the axis (and the end, with terminal lines) of a true cylinder.

    Args:
        limbs: >= 2 limb edges (the true lines of both images' limbs).
        axis_point: (3,) a true axis point in `cam` [m]; the bound's axis point is the true
            axis point closest to it.
        axis_dir: (3,) the true direction.
        radius: the pipe radius [m] (known).
        terminals: the terminal edges of the seen end (their planes support the end cap).
    """
    u = np.asarray(axis_dir, float).reshape(3)
    u = u / np.linalg.norm(u)
    p = np.asarray(axis_point, float).reshape(3)
    planes, covs, pivots = zip(*(edge_plane(e) for e in limbs), strict=True)
    P, S, C = np.array(planes), np.array(covs), np.array(pivots)
    N, dd = P[:, :3], P[:, 3]
    w = np.ones(len(dd))
    e, L = _whitened(N, dd, C, p, u, radius, w, 1.0, S)
    B = perpendicular_basis(u)
    J = _jacobian(N @ B, L)
    H = np.einsum("kia,kib->ab", J, J)
    cov = axis_covariance(np.linalg.inv(H), p, u, B, p)
    axis = Axis(
        point=p, direction=u, cov=0.5 * (cov + cov.T), residuals=e[:, 0] * 0.0,
        tilt_residuals=N @ u, weights=w, chi2=0.0, dof=2 * len(dd) - 4, radius=float(radius),
        radius_fit=None, radius_sigma=None, radius_note="bound", n_planes=len(dd),
        cameras_used="both", method="cramer-rao", reference=p,
    )  # fmt: skip
    if not terminals:
        return Bound(axis, None)
    var_axis, info_plane = None, 0.0
    for t in terminals:
        plane, cov_n, centre = edge_plane(t)
        ep = end_point(axis, plane, centre=centre, normal_cov=cov_n, max_incidence_rad=np.pi)
        if ep is None:
            continue
        var_axis = ep.sigma_along**2 - ep.var_terminal
        info_plane += 1.0 / max(ep.var_terminal, 1e-300)
    if var_axis is None:
        return Bound(axis, None)
    return Bound(axis, var_axis + 1.0 / info_plane)
