"""Cameras behind flat ports: a lens in air, then a glass plate, then water (DESIGN.md section 7).

Frames: everything is in the camera's optical frame (OpenCV: x right, y down, z forward), its
origin the lens' projection centre. The port is a glass plate with parallel faces, its unit
normal `normal` pointing out into the water: the inner (air-glass) surface is the plane
normal . X = d0, the outer (glass-water) surface normal . X = d0 + thickness.

Back-projection (pixel -> water ray): the lens gives the air ray through the centre; it meets the
inner surface, refracts into the glass (Snell, vector form: t = eta i + (eta cos_i - cos_t) N,
N the normal facing the incoming ray), crosses the glass, refracts into the water. The water ray
starts on the outer surface.

Projection (water point -> pixel): the air ray, the port normal and the point lie in one plane
(the plane of refraction, through the optical centre and along the normal). In it the ray is a
function of one unknown, u = tan(theta_air) (the air ray's angle to the normal); its radial
distance from the normal axis at the point's depth, r(u), grows strictly with u, so
r(u) = r_point is solved by a bracketed (safeguarded) Newton iteration, vectorised over points.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import numpy.typing as npt

from pipevision.camera import CameraModel, _frozen_array
from pipevision.errors import CalibrationError
from pipevision.stereo import StereoRig
from pipevision.transforms import check_T, invert_T

N_AIR = 1.0
_NEWTON_ITERATIONS = 60
_TOL_M = 1e-13  # |r(u) - r_point| to reach, relative to max(1, r_point) [m]


@dataclass(frozen=True)
class FlatPort:
    """A flat glass port in front of a lens; lengths [m], normal in the camera frame."""

    d0_m: float  # distance from the projection centre to the inner surface, along normal [m]
    normal: np.ndarray  # (3,) unit normal in the camera frame, pointing out into the water
    thickness_m: float = 0.01  # glass thickness [m]
    n_glass: float = 1.49  # refractive index of the glass (acrylic 1.49, BK7 1.52)
    n_water: float = 1.335  # refractive index of the water (sea water ~1.34)

    def __post_init__(self) -> None:
        nrm = np.asarray(self.normal, float).reshape(-1)
        if nrm.shape != (3,) or not np.all(np.isfinite(nrm)) or np.linalg.norm(nrm) == 0:
            raise CalibrationError(f"port normal must be a finite non-zero 3-vector, got {nrm}")
        if abs(np.linalg.norm(nrm) - 1.0) > 1e-14:  # keep a file's unit normal bit for bit
            nrm = nrm / np.linalg.norm(nrm)
        if nrm[2] <= 0.1:
            raise CalibrationError(
                f"port normal {nrm.round(4).tolist()} does not face forward (z must be > 0.1); "
                "give the normal pointing out of the housing, along the optical axis"
            )
        for name in ("d0_m", "thickness_m"):
            if not (np.isfinite(getattr(self, name)) and getattr(self, name) >= 0):
                raise CalibrationError(f"port {name} must be >= 0 [m], got {getattr(self, name)}")
        for name in ("n_glass", "n_water"):
            if not (np.isfinite(getattr(self, name)) and getattr(self, name) >= 1.0):
                raise CalibrationError(f"port {name} must be >= 1, got {getattr(self, name)}")
        object.__setattr__(self, "normal", _frozen_array(nrm))
        for name in ("d0_m", "thickness_m", "n_glass", "n_water"):
            object.__setattr__(self, name, float(getattr(self, name)))

    def _key(self) -> tuple:
        return (self.d0_m, self.normal.tobytes(), self.thickness_m, self.n_glass, self.n_water)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, FlatPort):
            return NotImplemented
        return self._key() == other._key()

    def __hash__(self) -> int:
        return hash(self._key())


def refract(i: np.ndarray, normal: np.ndarray, eta: float) -> np.ndarray:
    """Refract unit directions through a surface (Snell's law in vector form).

    Args:
        i: (N, 3) unit directions of the incoming rays.
        normal: (3,) unit surface normal on the side the rays go to (normal . i > 0).
        eta: n_from / n_to.

    Returns:
        (N, 3) unit refracted directions; nan rows where the ray is totally reflected.
    """
    cos_i = i @ normal
    k = 1.0 - eta**2 * (1.0 - cos_i**2)
    with np.errstate(invalid="ignore"):
        cos_t = np.where(k >= 0, np.sqrt(np.maximum(k, 0.0)), np.nan)
    # N facing the incoming ray is -normal: t = eta i + (eta cos_i - cos_t) (-normal)
    return eta * i - (eta * cos_i - cos_t)[:, None] * normal


@dataclass(frozen=True)
class RefractiveCamera:
    """A lens (calibrated in air) behind a flat port: pixels <-> rays and points in water."""

    lens: CameraModel  # intrinsics and distortion, as calibrated in air
    port: FlatPort

    @property
    def width(self) -> int:
        """Image width [px]."""
        return self.lens.width

    @property
    def height(self) -> int:
        """Image height [px]."""
        return self.lens.height

    def scaled(self, factor: float) -> RefractiveCamera:
        """The same camera for images resized by `factor` (see CameraModel.scaled)."""
        return RefractiveCamera(self.lens.scaled(factor), self.port)

    def air_to_water(self, a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Water rays of (N, 3) unit air directions from the centre: (origins, directions).

        Origins (N, 3) [m] are on the outer surface; directions (N, 3) unit. Rays that do not
        reach the port (normal . a <= 0) are nan.
        """
        p = self.port
        n = p.normal
        with np.errstate(invalid="ignore", divide="ignore"):
            cos_a = a @ n
            cos_a = np.where(cos_a > 1e-12, cos_a, np.nan)
            p1 = a * (p.d0_m / cos_a)[:, None]
            g = refract(a, n, N_AIR / p.n_glass)
            p2 = p1 + g * (p.thickness_m / (g @ n))[:, None]
            w = refract(g, n, p.n_glass / p.n_water)
        return p2, w

    def water_rays(self, uv: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Back-project (N, 2) distorted pixels to water rays: (origins [m], unit directions)."""
        xy = self.lens.normalize(np.asarray(uv, float).reshape(-1, 2))
        a = np.column_stack([xy, np.ones(len(xy))])
        a /= np.linalg.norm(a, axis=1, keepdims=True)
        return self.air_to_water(a)

    def unproject(self, uv: npt.ArrayLike) -> np.ndarray:
        """(N, 3) water ray directions (x, y, 1) of (N, 2) pixels; their origins left out.

        Only for uses that need where a pixel looks, not from where (e.g. drawing poses).
        """
        d = self.water_rays(uv)[1]
        return d / d[:, 2:3]

    def pixel_rays(self) -> tuple[np.ndarray, np.ndarray]:
        """(H*W, 3) water ray origins [m] and unit directions of every pixel centre (cached)."""
        return _pixel_water_rays(self)

    def air_directions(self, P_cam: npt.ArrayLike) -> np.ndarray:
        """(N, 3) unit air directions whose water rays pass through (N, 3) points [m].

        nan for points not beyond the outer surface.
        """
        P = np.asarray(P_cam, float).reshape(-1, 3)
        p = self.port
        n = p.normal
        z = P @ n
        radial = P - z[:, None] * n
        r = np.linalg.norm(radial, axis=1)
        u = _solve_tan_air(r, z, p)
        with np.errstate(invalid="ignore", divide="ignore"):
            e_r = np.where(r[:, None] > 1e-300, radial / np.maximum(r, 1e-300)[:, None], 0.0)
        cos_a = 1.0 / np.sqrt(1.0 + u * u)
        return cos_a[:, None] * n + (u * cos_a)[:, None] * e_r

    def project(self, P_cam: npt.ArrayLike) -> np.ndarray:
        """Project (N, 3) water points [m] in the camera frame to (N, 2) distorted pixels.

        Points not beyond the port's outer surface come back as nan.
        """
        return self.lens.project(self.air_directions(P_cam))


@dataclass(frozen=True, eq=False)
class RefractiveRig:
    """Two cameras behind flat ports and their relative pose (lens centres, `cam` = left)."""

    left: RefractiveCamera
    right: RefractiveCamera
    T_right_left: np.ndarray  # (4, 4) maps left-camera points into the right camera frame

    def __post_init__(self) -> None:
        try:
            T = check_T(self.T_right_left, "T_right_left")
        except ValueError as err:
            raise CalibrationError(f"{err}; pass a rigid transform") from err
        if self.left.lens.size != self.right.lens.size:
            raise CalibrationError(
                f"left lens is {self.left.width}x{self.left.height} but right lens is "
                f"{self.right.width}x{self.right.height}; a stereo rig needs equal image sizes"
            )
        object.__setattr__(self, "T_right_left", _frozen_array(T))

    @property
    def T_left_right(self) -> np.ndarray:
        """(4, 4) pose of the right camera in the left camera frame."""
        return invert_T(self.T_right_left)

    def scaled(self, factor: float) -> RefractiveRig:
        """The rig of images resized by `factor` (2x2 binning: 0.5)."""
        return RefractiveRig(self.left.scaled(factor), self.right.scaled(factor), self.T_right_left)

    def lens_rig(self) -> StereoRig:
        """The lenses alone as a `StereoRig` (the in-air calibration of the same rig)."""
        return StereoRig(self.left.lens, self.right.lens, self.T_right_left)


def _radial_at(u: np.ndarray, z: np.ndarray, p: FlatPort) -> tuple[np.ndarray, np.ndarray]:
    """r(u) [m], the ray's distance from the normal axis at depth z, and dr/du."""
    s_a = u / np.sqrt(1.0 + u * u)
    ds_a = (1.0 + u * u) ** -1.5
    out_r = p.d0_m * u
    out_dr = np.full_like(u, p.d0_m)
    for n_medium, length in ((p.n_glass, p.thickness_m), (p.n_water, z - p.d0_m - p.thickness_m)):
        s = s_a * (N_AIR / n_medium)
        c = np.sqrt(1.0 - s * s)
        tan = s / c
        dtan = (N_AIR / n_medium) * ds_a / c**3  # d tan / d s = 1 / c^3
        out_r = out_r + length * tan
        out_dr = out_dr + length * dtan
    return out_r, out_dr


def _solve_tan_air(r: np.ndarray, z: np.ndarray, p: FlatPort) -> np.ndarray:
    """tan(theta_air) (N,) of the rays reaching radius r [m] at depth z [m] along the normal.

    r(u) starts at 0, increases strictly, and is concave (the tangents saturate), so its slope
    at 0 gives a start u0 = r / r'(0) with r(u0) <= r; the bracket's upper end is found by
    doubling, and Newton steps leaving the bracket are replaced by bisection. nan where z is
    not beyond the outer surface or no ray reaches the point (beyond the critical angle).
    """
    water = z > p.d0_m + p.thickness_m
    zz = np.where(water, z, np.nan)
    slope0 = p.d0_m + p.thickness_m * N_AIR / p.n_glass + (zz - p.d0_m - p.thickness_m) / p.n_water
    with np.errstate(invalid="ignore"):
        u = np.where(water, r / slope0, np.nan)
        lo = u.copy()
        hi = 2.0 * u + 1e-12
        for _ in range(64):
            short = water & (_radial_at(hi, zz, p)[0] < r)
            if not short.any():
                break
            hi = np.where(short, hi * 2.0, hi)
        reachable = water & ~(_radial_at(hi, zz, p)[0] < r)
        tol = _TOL_M * np.maximum(1.0, r)
        for _ in range(_NEWTON_ITERATIONS):
            f, df = _radial_at(u, zz, p)
            f = f - r
            done = ~(np.abs(f) > tol)
            if np.all(done | ~reachable):
                break
            lo = np.where(f < 0, u, lo)
            hi = np.where(f > 0, u, hi)
            nxt = u - f / df
            nxt = np.where((nxt > lo) & (nxt < hi), nxt, 0.5 * (lo + hi))
            u = np.where(done, u, nxt)
    return np.where(reachable, u, np.nan)


@lru_cache(maxsize=4)
def _pixel_water_rays(camera: RefractiveCamera) -> tuple[np.ndarray, np.ndarray]:
    w, h = camera.width, camera.height
    u, v = np.meshgrid(np.arange(w, dtype=float), np.arange(h, dtype=float))
    o, d = camera.water_rays(np.column_stack([u.ravel(), v.ravel()]))
    o.setflags(write=False)
    d.setflags(write=False)
    return o, d
