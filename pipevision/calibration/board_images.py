"""Simple synthetic checkerboard views: random board poses in view and exact grey images.

`BoardImager` draws a lone board (no water, no arm) through a camera model's exact distortion,
fast enough for unit tests; `board_views` draws board poses that both cameras of a rig see
well. The rendered in-water sets of `pipevision.sim.render.calibration_set` share the configuration
and the view test.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from pipevision.camera import CameraModel
from pipevision.errors import CalibrationError, ImageError
from pipevision.housing import RefractiveCamera, RefractiveRig
from pipevision.stereo import StereoRig
from pipevision.transforms import make_T, rot_z

BoardRig = StereoRig | RefractiveRig  # pinhole cameras, or cameras behind flat ports
BoardCamera = CameraModel | RefractiveCamera


@dataclass(frozen=True)
class SyntheticSetConfig:
    """How a synthetic calibration set is drawn and rendered."""

    n_views: int = 15  # views to keep
    cols: int = 9  # board inner corners along x
    rows: int = 6  # board inner corners along y
    square_m: float = 0.04  # board square [m]
    bracket_m: float = 0.3  # board centre to the side of the wrist axis (link x) [m]
    reach_m: float = 0.25  # board plane beyond the wrist (link z) [m]
    range_m: tuple[float, float] = (0.7, 1.2)  # camera to board centre [m]
    max_tilt_deg: float = 40.0  # board normal vs. the line of sight, at most
    margin: float = 0.04  # keep every corner this fraction of the width inside each image
    condition: str = "clear"  # water condition of the renderer
    scale: float = 0.5  # render the rig at this scale (0.5: 646x482 from the sim calibration)
    depth_m: float = 1.5  # vehicle depth (the pool floor at 4 m is the background) [m]
    seed: int = 0  # seeds the poses and the sensor noise


def object_points(cfg: SyntheticSetConfig) -> np.ndarray:
    """(N, 3) board corners [m] in the board frame, OpenCV order (as corners.Board)."""
    P = np.zeros((cfg.cols * cfg.rows, 3))
    P[:, :2] = np.mgrid[0 : cfg.cols, 0 : cfg.rows].T.reshape(-1, 2) * cfg.square_m
    return P


def view_ok(T_cam_board: np.ndarray, rig: BoardRig, cfg: SyntheticSetConfig) -> bool:
    """The whole board is inside both images (with the margin) and not too oblique.

    `rig` is a StereoRig, or anything with left/right cameras that `project` (width, height)
    and T_right_left, such as a `pipevision.housing.RefractiveRig`.
    """
    P_cam = object_points(cfg) @ T_cam_board[:3, :3].T + T_cam_board[:3, 3]
    if P_cam[:, 2].min() < 0.3:
        return False
    for cam, T in ((rig.left, np.eye(4)), (rig.right, rig.T_right_left)):
        uv = cam.project(P_cam @ T[:3, :3].T + T[:3, 3])
        m = cfg.margin * cam.width
        if not (np.all(np.isfinite(uv)) and uv[:, 0].min() > m and uv[:, 1].min() > m):
            return False
        if uv[:, 0].max() > cam.width - m or uv[:, 1].max() > cam.height - m:
            return False
    c = P_cam.mean(axis=0)
    cos_tilt = float(T_cam_board[:3, 2] @ c / np.linalg.norm(c))
    return cos_tilt > np.cos(np.radians(cfg.max_tilt_deg))


def random_board_pose(
    rng: np.random.Generator, rig: BoardRig, cfg: SyntheticSetConfig
) -> np.ndarray:
    """A random board pose in the left camera: range, place in the image, tilt and turn.

    `rig`: a StereoRig, or a RefractiveRig (its water rays' directions are used).
    """
    cam = rig.left
    u = rng.uniform(0.25, 0.75) * cam.width
    v = rng.uniform(0.25, 0.75) * cam.height
    ray = cam.unproject(np.array([[u, v]]))[0]
    ray /= np.linalg.norm(ray)
    c = ray * rng.uniform(*cfg.range_m)
    axis = np.cross(ray, rng.normal(size=3))
    axis /= np.linalg.norm(axis)
    tilt = np.radians(rng.uniform(5.0, cfg.max_tilt_deg - 5.0))
    R_tilt = cv2.Rodrigues(axis * tilt)[0]
    z = R_tilt @ ray
    x0 = np.cross([0.0, 1.0, 0.0], z)
    x0 /= np.linalg.norm(x0)
    R = np.column_stack([x0, np.cross(z, x0), z]) @ rot_z(rng.uniform(-0.6, 0.6))
    centre = np.array([(cfg.cols - 1) * cfg.square_m / 2, (cfg.rows - 1) * cfg.square_m / 2, 0])
    return make_T(R, c - R @ centre)


class BoardImager:
    """Fast images of a lone checkerboard seen by a camera (no water, no arm): for unit tests.

    Each pixel is split into `supersample` x `supersample` rays through the exact (distorted)
    camera model, intersected with the board plane and shaded black/white (grey outside the
    board), then averaged; Gaussian noise is added. Corner positions then match
    camera.project of the board's corners to a few hundredths of a pixel. A camera behind a
    flat port (`pipevision.housing.RefractiveCamera`) casts its exact water rays.
    """

    def __init__(self, camera: BoardCamera, supersample: int = 3) -> None:
        self.camera = camera
        n = supersample
        offs = (np.arange(n) + 0.5) / n - 0.5
        u, v = np.meshgrid(np.arange(camera.width, dtype=float), np.arange(camera.height))
        du, dv = np.meshgrid(offs, offs)
        uv = np.stack([u[..., None] + du.ravel(), v[..., None] + dv.ravel()], axis=-1)
        self._origins: np.ndarray | None = None
        self._rays: np.ndarray
        if isinstance(camera, RefractiveCamera):
            self._origins, self._rays = camera.water_rays(uv.reshape(-1, 2))
        else:
            self._rays = camera.unproject(uv.reshape(-1, 2))  # (H * W * n * n, 3)
        self._n = n * n

    def image(
        self,
        cols: int,
        rows: int,
        square_m: float,
        T_cam_board: np.ndarray,
        rng: np.random.Generator | None = None,
        noise: float = 1.0,
    ) -> np.ndarray:
        """(H, W) uint8 image of the board (cols x rows inner corners) at T_cam_board."""
        R, t = T_cam_board[:3, :3], T_cam_board[:3, 3]
        n = R[:, 2]
        d = self._rays
        o = self._origins
        with np.errstate(divide="ignore", invalid="ignore"):
            if o is None:
                lam = (n @ t) / (d @ n)
                P_b = (lam[:, None] * d - t) @ R  # board coordinates of the hits
            else:
                lam = (n @ t - o @ n) / (d @ n)
                P_b = (o + lam[:, None] * d - t) @ R
        x, y = P_b[:, 0] / square_m, P_b[:, 1] / square_m
        hit = np.isfinite(lam) & (lam > 0)
        on = hit & (x > -1.5) & (x < cols + 0.5) & (y > -1.5) & (y < rows + 0.5)
        squares = on & (x >= -1) & (x < cols) & (y >= -1) & (y < rows)
        black = squares & ((np.floor(x).astype(int) + np.floor(y).astype(int)) % 2 == 1)
        val = np.where(on, 215.0, 110.0)
        val[black] = 35.0
        img = val.reshape(self.camera.height, self.camera.width, self._n).mean(axis=2)
        if rng is not None and noise > 0:
            img = img + rng.normal(0.0, noise, img.shape)
        return np.clip(np.rint(img), 0, 255).astype(np.uint8)


def board_views(
    rig: StereoRig, cfg: SyntheticSetConfig, n: int, rng: np.random.Generator
) -> np.ndarray:
    """(n, 4, 4) random board poses T_cam_board in good view of both cameras (no arm)."""
    out = []
    for _ in range(200 * n):
        T = random_board_pose(rng, rig, cfg)
        if view_ok(T, rig, cfg):
            out.append(T)
            if len(out) == n:
                return np.array(out)
    raise CalibrationError(f"found {len(out)} of {n} board poses in view; widen cfg ranges")


def write_board_stereo_set(
    rig: BoardRig,
    Ts_cam_board: np.ndarray,
    cfg: SyntheticSetConfig,
    folder: str | Path,
    rng: np.random.Generator,
    supersample: int = 2,
) -> tuple[list[str], list[str]]:
    """Write BoardImager stereo images of the board at each pose: left_NN.png, right_NN.png.

    `rig`: a StereoRig, or a RefractiveRig (cameras behind flat ports).

    Returns:
        (left paths, right paths).
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    imagers = (BoardImager(rig.left, supersample), BoardImager(rig.right, supersample))
    paths: tuple[list[str], list[str]] = ([], [])
    for i, T in enumerate(Ts_cam_board):
        for k, (side, T_side) in enumerate((("left", T), ("right", rig.T_right_left @ T))):
            img = imagers[k].image(cfg.cols, cfg.rows, cfg.square_m, T_side, rng)
            path = folder / f"{side}_{i:02d}.png"
            if not cv2.imwrite(str(path), img):
                raise ImageError(f"could not write {path}")
            paths[k].append(str(path))
    return paths
