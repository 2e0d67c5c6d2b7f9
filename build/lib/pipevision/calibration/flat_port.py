"""Flat-port calibration: the ports' distance and normal, and the stereo pose, from in-water boards.

As calibmar does, the lenses come from an in-air calibration (`--air-calib`); the in-water board
views then fix, by least squares on the refracted reprojection error, each port's distance d0
and normal (glass thickness and index given), the right lens' pose in the left one's frame,
every board pose and, with `PortConfig(n_water=None)`, the water's refractive index (one for
both ports; else it is held at `PortConfig.n_water`, 1.335). The start is the in-water pinhole
calibration of the same corners (its board poses), the in-air T_right_left and ports 2 cm out,
facing along the optical axes. Without the in-air lenses, their intrinsics and distortion are
estimated too; the focal length and the port distance are then strongly correlated, which the
result says, and the water index is held (it would only rescale the focal lengths).

The water index matters, the glass hardly: with the lenses known from air, the water index sets
the port's angular magnification, which no d0 or normal absorbs. Exact ray-level checks
(tests/test_port_reference.py, 15 views, 0.05 px corner noise, pipes at 1-3 m): a true index
0.005 below the assumed one moves the fitted d0 by ~2-6 mm and biases the pipe axis by ~0.7 cm,
0.01 above by ~1 cm, while the corners' RMS grows by only ~0.005 px; estimating it removes the
bias. A 1 mm thickness error or glass of 1.50-1.52 instead of 1.49 moves d0 by 0.1-0.2 mm and
the axis by < 0.01 cm: thickness and glass index stay given.

Parameters x: [d0, nx, ny] per camera (normal (nx, ny, 1) normalised), T_right_left
(rotation vector, translation [m]), the water index (when estimated), per view the board pose
in `cam` (rotation vector, translation [m]), and, when the lenses are estimated,
[fx, fy, cx, cy, k1, k2, p1, p2] per camera.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from pipevision.calibration.corners import Board
from pipevision.camera import CameraModel
from pipevision.errors import CalibrationError, ConfigError
from pipevision.housing import FlatPort, RefractiveCamera, RefractiveRig
from pipevision.stereo import StereoRig
from pipevision.transforms import make_T

N_WATER_START = 1.335  # the water index the fit starts from (fresh water 1.333, sea ~1.34)
_MISS_PX = 100.0  # residual of a corner the model cannot project (outside the port's view)
LENS_WARNING = (
    "no in-air lens calibration given (--air-calib): the lenses are estimated from the "
    "in-water views together with the ports; focal length and port distance are strongly "
    "correlated, so expect the port distance off by millimetres. Calibrate the lenses in air "
    "first (pipevision calibrate stereo on in-air images) and pass that folder"
)


@dataclass(frozen=True)
class PortConfig:
    """What is known of the ports, and where the estimate starts."""

    thickness_m: float = 0.010  # glass thickness [m]
    n_glass: float = 1.49  # refractive index of the glass (acrylic)
    # refractive index of the water, held fixed; None estimates it (from N_WATER_START, both
    # ports in the same water) when the lenses come from air: recommended (module docstring)
    n_water: float | None = N_WATER_START
    d0_start_m: float = 0.02  # the port distance the solver starts from [m]
    max_evaluations: int = 100  # solver iterations (residual evaluations) at most

    def __post_init__(self) -> None:
        """Refractive indices are >= 1, the glass is not thinner than nothing."""
        for name in ("n_glass", "n_water"):
            if getattr(self, name) is None:
                continue
            v = float(getattr(self, name))
            if not (np.isfinite(v) and v >= 1.0):
                raise ConfigError(f"PortConfig.{name} must be a refractive index >= 1, got {v}")
        if not (np.isfinite(self.thickness_m) and self.thickness_m >= 0):
            raise ConfigError(f"PortConfig.thickness_m must be >= 0 [m], got {self.thickness_m}")

    @property
    def n_water_start(self) -> float:
        """The water index the fit starts from (or holds, when given)."""
        return N_WATER_START if self.n_water is None else float(self.n_water)


@dataclass(frozen=True)
class FlatPortCalibration:
    """The estimated ported rig and how well it explains the in-water corners."""

    housing: RefractiveRig  # lenses (given or estimated), ports, T_right_left
    rms_px: float  # refracted reprojection RMS over both images of all views [px]
    per_view_rms_px: np.ndarray  # (N, 2) per view, left and right [px]
    Ts_cam_board: np.ndarray  # (N, 4, 4) board poses in `cam`
    d0_sigma_m: tuple[float, float]  # standard deviations of d0, left and right [m]
    normal_sigma_deg: tuple[float, float]  # of the normals' directions [deg]
    lens_estimated: bool  # True when no in-air lens calibration was given
    warnings: tuple[str, ...]
    n_evaluations: int  # residual evaluations the solver used
    n_water_sigma: float | None = None  # standard deviation of the fitted water index (None: held)


def _lens(cam: CameraModel, v: np.ndarray) -> CameraModel:
    K = np.array([[v[0], 0.0, v[2]], [0.0, v[1], v[3]], [0.0, 0.0, 1.0]])
    return CameraModel(cam.width, cam.height, K, np.append(v[4:8], 0.0), "plumb_bob", cam.name)


def _lens_vector(cam: CameraModel) -> np.ndarray:
    return np.array([cam.fx, cam.fy, cam.cx, cam.cy, *cam.D[:4]])


class _Problem:
    """The parameter layout, the model it encodes, and the residuals."""

    def __init__(
        self, lenses: Sequence[CameraModel], P_board: np.ndarray, uv: np.ndarray,
        cfg: PortConfig, estimate_lens: bool,
    ) -> None:  # fmt: skip
        self.lenses, self.P, self.uv, self.cfg = list(lenses), P_board, uv, cfg
        self.n_views = uv.shape[1]
        self.estimate_lens = estimate_lens
        self.fit_water = cfg.n_water is None and not estimate_lens
        self.pose0 = 12 + int(self.fit_water)  # where the board poses start in x
        self.n_global = self.pose0 + (16 if estimate_lens else 0)

    def unpack(self, x: np.ndarray) -> tuple[RefractiveRig, np.ndarray]:
        lenses = self.lenses
        if self.estimate_lens:
            lv = x[self.pose0 + 6 * self.n_views :]
            lenses = [_lens(lenses[0], lv[:8]), _lens(lenses[1], lv[8:16])]
        n_water = float(x[12]) if self.fit_water else self.cfg.n_water_start
        cams = []
        for c in range(2):
            d0, nx, ny = x[3 * c : 3 * c + 3]
            port = FlatPort(d0, np.array([nx, ny, 1.0]), self.cfg.thickness_m, self.cfg.n_glass,
                            n_water)  # fmt: skip
            cams.append(RefractiveCamera(lenses[c], port))
        T_rl = make_T(Rotation.from_rotvec(x[6:9]).as_matrix(), x[9:12])
        poses = x[self.pose0 : self.pose0 + 6 * self.n_views].reshape(-1, 6)
        Ts = np.array([make_T(Rotation.from_rotvec(p[:3]).as_matrix(), p[3:]) for p in poses])
        return RefractiveRig(cams[0], cams[1], T_rl), Ts

    def pack(self, rig: RefractiveRig, Ts: np.ndarray) -> np.ndarray:
        x = []
        for cam in (rig.left, rig.right):
            n = cam.port.normal
            x += [cam.port.d0_m, n[0] / n[2], n[1] / n[2]]
        T = rig.T_right_left
        x += [*Rotation.from_matrix(T[:3, :3]).as_rotvec(), *T[:3, 3]]
        if self.fit_water:
            x.append(rig.left.port.n_water)
        for T in Ts:
            x += [*Rotation.from_matrix(T[:3, :3]).as_rotvec(), *T[:3, 3]]
        if self.estimate_lens:
            x += [*_lens_vector(rig.left.lens), *_lens_vector(rig.right.lens)]
        return np.array(x, float)

    def residuals(self, x: np.ndarray) -> np.ndarray:
        rig, Ts = self.unpack(x)
        P_cam = np.einsum("vij,kj->vki", Ts[:, :3, :3], self.P) + Ts[:, None, :3, 3]
        P_cam = P_cam.reshape(-1, 3)
        T = rig.T_right_left
        out = []
        for c, (cam, P) in enumerate(
            ((rig.left, P_cam), (rig.right, P_cam @ T[:3, :3].T + T[:3, 3]))
        ):
            r = cam.project(P) - self.uv[c].reshape(-1, 2)
            r[~np.isfinite(r)] = _MISS_PX
            out.append(r.ravel())
        return np.concatenate(out)

    def residuals_safe(self, x: np.ndarray) -> np.ndarray:
        """The residuals, or _MISS_PX everywhere where x is no valid model (a port behind)."""
        try:
            return self.residuals(x)
        except CalibrationError:
            return np.full(2 * self.uv[0].size, _MISS_PX)

    def jacobian(self, x: np.ndarray) -> np.ndarray:
        """Dense forward-difference Jacobian; the board poses' columns in 6 grouped steps.

        A view's pose moves only that view's residuals, so one step of pose component k in
        every view at once gives all their columns k.
        """
        f0 = self.residuals_safe(x)
        J = np.zeros((len(f0), len(x)))
        h = 1e-6 * np.maximum(np.abs(x), 0.1)
        pose0 = self.pose0
        globals_ = [j for j in range(len(x)) if not pose0 <= j < pose0 + 6 * self.n_views]
        for j in globals_:
            xj = x.copy()
            xj[j] += h[j]
            J[:, j] = (self.residuals_safe(xj) - f0) / h[j]
        rows = self._view_rows()
        for k in range(6):
            cols = pose0 + 6 * np.arange(self.n_views) + k
            xk = x.copy()
            xk[cols] += h[cols]
            df = self.residuals_safe(xk) - f0
            for v, col in enumerate(cols):
                J[rows[v], col] = df[rows[v]] / h[col]
        return J

    def _view_rows(self) -> list[np.ndarray]:
        n2 = self.P.shape[0] * 2
        per_cam = self.n_views * n2
        return [np.concatenate([c * per_cam + v * n2 + np.arange(n2) for c in range(2)])
                for v in range(self.n_views)]  # fmt: skip


def calibrate_flat_ports(
    corners_left: Sequence[np.ndarray],
    corners_right: Sequence[np.ndarray],
    board: Board,
    start_Ts_cam_board: np.ndarray,
    start_T_right_left: np.ndarray,
    lenses: StereoRig | None,
    pinhole: StereoRig,
    config: PortConfig | None = None,
) -> FlatPortCalibration:
    """Estimate both ports (and the stereo pose) from in-water board corners.

    Args:
        corners_left: per view, the (C, 2) board corners found in the left image [px].
        corners_right: the same views' corners in the right image, labelled alike [px].
        board: the checkerboard.
        start_Ts_cam_board: (N, 4, 4) start board poses in `cam` (the pinhole calibration's).
        start_T_right_left: (4, 4) start stereo pose (the in-air calibration's, or pinhole).
        lenses: the in-air lens calibration (its left and right cameras), or None to
            estimate the lenses too (with a warning).
        pinhole: the in-water pinhole calibration of the same views (the lens start when
            `lenses` is None: its focal lengths over the water index, no distortion).
        config: glass and water, the start and bounds.

    Raises:
        CalibrationError: the corner lists do not match, or the solver fails.
    """
    cfg = config or PortConfig()
    n = len(corners_left)
    if n != len(corners_right) or n != len(start_Ts_cam_board) or n < 3:
        raise CalibrationError(
            f"flat-port calibration needs >= 3 views with corners in both images and a start "
            f"pose each; got {len(corners_left)} left, {len(corners_right)} right, "
            f"{len(start_Ts_cam_board)} poses"
        )
    uv = np.array([np.asarray(corners_left, float), np.asarray(corners_right, float)])
    if uv.shape[2] != board.n_corners:
        raise CalibrationError(f"expected {board.n_corners} corners a view, got {uv.shape[2]}")
    warnings: list[str] = []
    estimate = lenses is None
    if lenses is None:
        warnings.append(LENS_WARNING)
        base = []
        for cam in (pinhole.left, pinhole.right):
            K = cam.K.copy()
            K[0, 0] /= cfg.n_water_start
            K[1, 1] /= cfg.n_water_start
            base.append(CameraModel(cam.width, cam.height, K, np.zeros(5), "plumb_bob", cam.name))
    else:
        if lenses.left.size != pinhole.left.size:
            raise CalibrationError(
                f"the in-air calibration is for {lenses.left.width}x{lenses.left.height} images, "
                f"the in-water images are {pinhole.left.width}x{pinhole.left.height}; pass an "
                "in-air calibration of the same cameras at the same resolution"
            )
        base = [lenses.left, lenses.right]
    prob = _Problem(base, board.object_points(), uv, cfg, estimate)
    nw0 = cfg.n_water_start
    ports = [FlatPort(cfg.d0_start_m, np.array([0.0, 0.0, 1.0]), cfg.thickness_m, cfg.n_glass, nw0)]
    ports *= 2
    rig0 = RefractiveRig(RefractiveCamera(base[0], ports[0]), RefractiveCamera(base[1], ports[1]),
                         start_T_right_left)  # fmt: skip
    x0 = prob.pack(rig0, np.asarray(start_Ts_cam_board, float))
    try:
        sol = least_squares(
            prob.residuals_safe, x0, jac=prob.jacobian, method="lm", x_scale="jac",
            max_nfev=cfg.max_evaluations,
        )  # fmt: skip
        rig, Ts = prob.unpack(sol.x)
    except (ValueError, np.linalg.LinAlgError, CalibrationError) as err:
        raise CalibrationError(f"flat-port least squares failed: {err}") from err
    r = sol.fun.reshape(2, n, -1, 2)
    per_view = np.sqrt(np.mean(np.sum(r**2, axis=3), axis=2)).T
    J = np.asarray(sol.jac)
    s2 = float(np.sum(sol.fun**2) / max(len(sol.fun) - len(sol.x), 1))
    cov = np.linalg.pinv(J.T @ J) * s2
    sd = np.sqrt(np.maximum(np.diag(cov), 0.0))
    d0_sigma = (float(sd[0]), float(sd[3]))
    normal_sigma = (float(np.degrees(np.hypot(sd[1], sd[2]))),
                    float(np.degrees(np.hypot(sd[4], sd[5]))))  # fmt: skip
    if not sol.success:
        warnings.append(f"the flat-port solver stopped early: {sol.message}")
    return FlatPortCalibration(
        housing=rig,
        rms_px=float(np.sqrt(np.mean(np.sum(r**2, axis=3)))),
        per_view_rms_px=per_view,
        Ts_cam_board=Ts,
        d0_sigma_m=d0_sigma,
        normal_sigma_deg=normal_sigma,
        lens_estimated=estimate,
        warnings=tuple(warnings),
        n_evaluations=int(sol.nfev),
        n_water_sigma=float(sd[12]) if prob.fit_water else None,
    )
