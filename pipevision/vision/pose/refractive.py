"""The pose stage behind flat ports: edge pixels to water rays, the axis fitted to rays.

The 2D stages run on the calibration folder's pinhole approximation (left.yaml/right.yaml):
its undistorted pixels hold the limb lines and their edge points. Each edge point goes back to
its raw pixel through that approximation's own distortion, then through the exact model
(`housing.yaml`: the lens calibrated in air, the port) to its water ray, in `cam`. The limbs'
rays are tangent to the cylinder (`cylinder_rays.fit_axis_to_rays`, started from the pinhole
approximation's plane fit). A terminal's rays all touch the end cap's rim: the plane that best
holds them stands for the pinhole model's terminal plane in `pipe_frame.end_point`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipevision.housing import RefractiveRig
from pipevision.stereo import StereoRig
from pipevision.vision.edges.types import Line2D
from pipevision.vision.pose.cylinder import Axis
from pipevision.vision.pose.cylinder_rays import fit_axis_to_rays
from pipevision.vision.pose.plane_noise import LineNoise

_LINE_STEP_PX = 4.0  # edge points along a line without stored points
_PLANE_RANGES_M = (0.5, 1.0, 2.0, 4.0)  # points along each terminal ray for its plane


@dataclass(frozen=True)
class PortGeometry:
    """The two models of a ported rig: the pinhole approximation and the exact one."""

    approx: StereoRig  # what the 2D stages use (undistorted pixels of its K)
    housing: RefractiveRig  # lenses (in air) and ports; `cam` = the left lens frame

    def rays(self, uv_undist: np.ndarray, right: bool) -> tuple[np.ndarray, np.ndarray]:
        """Water rays in `cam` of (N, 2) undistorted pixels of the approximation's camera.

        Returns origins (N, 3) [m] on the port's outer surface and unit directions (N, 3).
        """
        cam = self.approx.right if right else self.approx.left
        uv = np.asarray(uv_undist, float).reshape(-1, 2)
        xy = np.column_stack([(uv[:, 0] - cam.cx) / cam.fx, (uv[:, 1] - cam.cy) / cam.fy])
        xy_d = cam.distort(xy)
        raw = np.column_stack([cam.fx * xy_d[:, 0] + cam.cx, cam.fy * xy_d[:, 1] + cam.cy])
        o, d = (self.housing.right if right else self.housing.left).water_rays(raw)
        if right:
            T = self.housing.T_left_right
            o = o @ T[:3, :3].T + T[:3, 3]
            d = d @ T[:3, :3].T
        return o, d


def line_points(line: Line2D) -> np.ndarray:
    """(n, 2) the line's edge points, or points every 4 px between its endpoints."""
    if line.points is not None and len(line.points) >= 2:
        return np.asarray(line.points, float)
    a, b = line.endpoints
    n = max(int(np.linalg.norm(b - a) / _LINE_STEP_PX) + 1, 2)
    return a + np.linspace(0.0, 1.0, n)[:, None] * (b - a)


def axis_from_rays(
    geometry: PortGeometry,
    limbs: list[tuple[Line2D, bool]],
    start: Axis,
    sigma_rad: float,
    radius_sigma: float | None = None,
    line_weights: list[float] | None = None,
    line_noises: list[LineNoise] | None = None,
) -> Axis | None:
    """Refit an axis (started from the pinhole one) to the water rays of limb lines.

    Args:
        geometry: the rig's models.
        limbs: (line, right camera?) of every limb found.
        start: the pinhole approximation's axis.
        sigma_rad: standard deviation of one edge point's ray [rad] (~ sigma_px / f).
        radius_sigma: prior sigma of the radius [m] when both cameras see limbs (the radius is
            then estimated, `fit_axis_to_rays`); None keeps `start.radius` fixed.
        line_weights: per limb, the weight of each of its rays (its own fit's information,
            `plane_noise`: n_eff / (n s^2) with s in px and `sigma_rad` = 1 / f); None: all 1.
        line_noises: per limb, its own fit's noise (`plane_noise.line_noise`, bias included):
            the covariance is then the fit's for that noise (each line's offset and tilt moving
            all its rays together, `fit_axis_to_rays`'s `noise`); None: `sigma_rad` per ray.
    """
    Os, Ds, cams, Ws, shifted, factors = [], [], [], [], [], []
    for i, (line, right) in enumerate(limbs):
        pts = line_points(line)
        normal = line.line[:2] / np.hypot(line.line[0], line.line[1])
        both = pts if line_noises is None else np.vstack([pts, pts + normal])  # one call
        o, d = geometry.rays(both, right)
        ok = np.isfinite(o).all(axis=1) & np.isfinite(d).all(axis=1)
        if line_noises is not None:
            n = len(pts)
            o, d, o_s, d_s, ok = o[:n], d[:n], o[n:], d[n:], ok[:n] & ok[n:]
            shifted.append((o_s[ok], d_s[ok]))
            factors.append((i, _shift_factors(pts[ok], normal, line_noises[i])))
        Os.append(o[ok])
        Ds.append(d[ok])
        cams.append(np.full(int(ok.sum()), int(right)))
        Ws.append(np.full(int(ok.sum()), 1.0 if line_weights is None else line_weights[i]))
    O_all, D_all = np.vstack(Os), np.vstack(Ds)
    if len(O_all) < 4:
        return None
    noise = None
    if line_noises is not None:
        F = np.zeros((len(O_all), 2 * len(limbs)))
        row = 0
        for i, f in factors:
            F[row : row + len(f), 2 * i : 2 * i + 2] = f
            row += len(f)
        noise = (np.vstack([a for a, _ in shifted]), np.vstack([b for _, b in shifted]), F)
    return fit_axis_to_rays(
        O_all, D_all, start.radius, start.point, start.direction, cameras=np.concatenate(cams),
        weights=np.concatenate(Ws), sigma_rad=sigma_rad, reference=start.reference,
        radius_sigma=radius_sigma, noise=noise,
    )  # fmt: skip


def _shift_factors(pts: np.ndarray, normal: np.ndarray, noise: LineNoise) -> np.ndarray:
    """(n, 2) each point's shift along the line's normal [px] per unit offset and tilt source.

    The line's offset (sigma_offset, at its centroid) moves every point alike; its turn (sigma
    angle) moves a point t px along the line from the centroid by t times it.
    """
    t = (pts - noise.centroid) @ np.array([-normal[1], normal[0]])
    return np.column_stack([np.full(len(pts), noise.sigma_offset_px), t * noise.sigma_angle_rad])


def terminal_plane_from_rays(
    geometry: PortGeometry, line: Line2D, right: bool, pinhole_plane: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The (4,) plane best holding a terminal line's water rays, and its pivot (3,) [m].

    The plane is the least-squares plane of points along the rays (at 0.5-4 m), signed like
    `pinhole_plane` (the pipe on its positive side); the pivot is the rays' mean origin.
    """
    o, d = geometry.rays(line_points(line), right)
    ok = np.isfinite(o).all(axis=1) & np.isfinite(d).all(axis=1)
    o, d = o[ok], d[ok]
    P = np.vstack([o] + [o + s * d for s in _PLANE_RANGES_M])
    c = P.mean(axis=0)
    n = np.linalg.svd(P - c)[2][-1]
    if n @ pinhole_plane[:3] < 0:
        n = -n
    return np.append(n, -n @ c), o.mean(axis=0)
