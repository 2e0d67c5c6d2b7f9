"""Ideal board views through flat ports, and the best in-water pinhole approximation of a rig.

A pinhole model fitted to in-water views of cameras behind flat ports (what `calibrate stereo`
gives, and what MARIS used) absorbs most of the refraction into its focal length and radial
distortion, but its rays all pass through one centre, which the refracted rays do not. The
approximation here is that fit to exact (noise-free) corners, for the calibration folders of
rendered port rigs (`calib/sim_port`) and for tests.
"""

from __future__ import annotations

import numpy as np

from pipevision.calibration.board_images import SyntheticSetConfig, board_views, object_points
from pipevision.calibration.corners import Board, Detection
from pipevision.calibration.intrinsics import CalibConfig
from pipevision.calibration.stereo_calib import stereo_calibrate
from pipevision.housing import RefractiveRig
from pipevision.stereo import StereoRig


def port_board_views(
    housing: RefractiveRig, cfg: SyntheticSetConfig, n: int, rng: np.random.Generator
) -> np.ndarray:
    """(n, 4, 4) random board poses T_cam_board whose corners both ported cameras see."""
    from pipevision.calibration.board_images import view_ok

    lens = housing.lens_rig()
    out: list[np.ndarray] = []
    for _ in range(50):
        for T in board_views(lens, cfg, n, rng):
            if view_ok(T, housing, cfg):
                out.append(T)
                if len(out) == n:
                    return np.array(out)
    raise ValueError(f"found {len(out)} of {n} board poses in view of the ported cameras")


def port_corners(
    housing: RefractiveRig, Ts_cam_board: np.ndarray, cfg: SyntheticSetConfig
) -> tuple[np.ndarray, np.ndarray]:
    """Exact corner pixels (N, C, 2) of boards at Ts_cam_board (N, 4, 4) in both cameras."""
    P_board = object_points(cfg)
    left, right = [], []
    for T in Ts_cam_board:
        P_cam = P_board @ T[:3, :3].T + T[:3, 3]
        left.append(housing.left.project(P_cam))
        P_right = P_cam @ housing.T_right_left[:3, :3].T + housing.T_right_left[:3, 3]
        right.append(housing.right.project(P_right))
    return np.array(left), np.array(right)


def pinhole_approximation(
    housing: RefractiveRig,
    n_views: int = 20,
    seed: int = 0,
    range_m: tuple[float, float] = (0.7, 2.0),
) -> StereoRig:
    """The plumb_bob stereo rig `calibrate stereo` fits to exact in-water board views.

    Args:
        housing: the ported rig.
        n_views: board views, drawn at `range_m` [m] from the left camera.
        seed: seeds the board poses.
        range_m: camera to board centre [m].
    """
    cfg = SyntheticSetConfig(range_m=range_m, margin=0.02)
    Ts = port_board_views(housing, cfg, n_views, np.random.default_rng(seed))
    uv_l, uv_r = port_corners(housing, Ts, cfg)
    size = (housing.left.width, housing.left.height)
    board = Board(cfg.cols, cfg.rows, cfg.square_m)

    def dets(uv: np.ndarray, side: str) -> list[Detection]:
        return [Detection(f"{side}_{i:02d}", c.astype(np.float32), size, "ideal")
                for i, c in enumerate(uv)]  # fmt: skip

    rig, *_ = stereo_calibrate(dets(uv_l, "left"), dets(uv_r, "right"), board, CalibConfig())
    return rig
