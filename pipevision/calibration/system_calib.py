"""System extrinsics: the camera in the arm base (and the vehicle) from a board on the wrist.

From images of a checkerboard rigidly held by the arm (or, eye-in-hand, a fixed board seen by a
camera on the arm) and the arm pose of each image: detect, pose the board in the camera, make
the corner labelling agree across views, solve (the paper's chain with a known board-to-wrist
transform, or hand-eye), refine on the reprojection error, and report how consistent it is.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from pipevision.calibration.corners import Board, Detection, detect_files, symmetries
from pipevision.calibration.handeye import (
    ARRANGEMENTS,
    HAND_EYE_METHODS,
    METHODS,
    ROBOT_WORLD_METHODS,
    HandEyeResult,
    arm_motion,
    calibrate_hand_eye,
    consistent_labels,
    solve_chain,
)
from pipevision.calibration.intrinsics import (
    CalibConfig,
    board_pose,
    calibrate_camera,
    check_image_size,
    outlier_views,
)
from pipevision.camera import CameraModel
from pipevision.errors import CalibrationError, ConfigError
from pipevision.transforms import rotation_angle


@dataclass(frozen=True)
class SystemConfig:
    """Options of the system (hand-eye) calibration."""

    arrangement: str = "eye-to-hand"  # camera fixed, board on the wrist (MARIS); or eye-in-hand
    method: str = "park"  # "chain" (known board mount) or a hand-eye solver, see handeye.METHODS
    refine: bool = True  # refine on the corners' reprojection error
    min_views: int = 6  # fewer usable views than this is an error
    drop_outliers: bool = False  # re-solve without views whose board error is far off
    calib: CalibConfig = field(default_factory=CalibConfig)  # intrinsics / detection options

    def __post_init__(self) -> None:
        if self.arrangement not in ARRANGEMENTS:
            raise ConfigError(
                f"arrangement must be one of {ARRANGEMENTS}, got {self.arrangement!r}"
            )
        if self.method not in METHODS:
            raise ConfigError(f"method must be one of {METHODS}, got {self.method!r}")


@dataclass(frozen=True)
class SystemCalibration:
    """A system calibration and the evidence for it."""

    result: HandEyeResult  # the solution (T_mount_cam, T_mount_board) and per-view figures
    camera: CameraModel  # the intrinsics used
    intrinsics_rms_px: float | None  # RMS of the intrinsic calibration done here, else None
    paths: tuple[str, ...]  # used images, in view order
    skipped: tuple[tuple[str, str], ...]  # (image, why) left out before solving
    outliers: tuple[str, ...]  # images whose board error is far above the rest
    dropped: tuple[str, ...]  # outliers left out of the result
    alternatives: dict[str, dict[str, float]]  # other solvers: median/max board error [m]
    corners: tuple[np.ndarray, ...]  # (n, 2) corners of each used view, consistently labelled

    @property
    def T_base_cam(self) -> np.ndarray:
        """(4, 4) camera in the arm base (eye-to-hand only)."""
        if self.result.arrangement != "eye-to-hand":
            raise CalibrationError("T_base_cam exists for the eye-to-hand arrangement only")
        return self.result.T_mount_cam


def _chain_flip(C: np.ndarray, H: np.ndarray, W: np.ndarray, board: Board) -> tuple[int, float]:
    """The grid symmetry (applied to all views) under which the chain's views agree best."""
    best, best_cost = 0, np.inf
    for k, s in enumerate(symmetries(board)):
        Cs = C @ s.T_board_board
        X = solve_chain(Cs, H, W)
        per_view = np.stack([h @ W @ np.linalg.inv(c) for h, c in zip(H, Cs, strict=True)])
        cost = float(np.median(np.linalg.norm(per_view[:, :3, 3] - X[:3, 3], axis=1)))
        cost += 0.1 * float(np.median([rotation_angle(p[:3, :3], X[:3, :3]) for p in per_view]))
        if cost < best_cost:
            best, best_cost = k, cost
    return best, best_cost


def calibrate_system(
    dets: Sequence[Detection],
    Ts_base_link: np.ndarray,
    board: Board,
    camera: CameraModel,
    config: SystemConfig,
    T_mount_board: np.ndarray | None = None,
) -> tuple[HandEyeResult, list[Detection], dict[str, dict[str, float]]]:
    """Solve the system calibration from detections with known intrinsics.

    Returns:
        (result, the detections relabelled consistently, the other solvers' board errors).
    """
    Ts = np.asarray(Ts_base_link, float)
    C = np.stack([board_pose(d, board, camera) for d in dets])
    syms = symmetries(board)
    labels = consistent_labels(C, Ts, board)
    dets = [d.relabelled(syms[k]) for d, k in zip(dets, labels, strict=True)]
    C = np.stack([c @ syms[k].T_board_board for c, k in zip(C, labels, strict=True)])
    H = arm_motion(Ts, config.arrangement)
    if T_mount_board is not None:
        k, _ = _chain_flip(C, H, T_mount_board, board)
        dets = [d.relabelled(syms[k]) for d in dets]
        C = C @ syms[k].T_board_board
    elif config.method == "chain":
        raise CalibrationError(
            "method 'chain' needs the board-to-wrist transform; pass --board-transform FILE "
            "or choose a hand-eye method (park, tsai, shah, ...)"
        )
    corners = [d.corners for d in dets]
    result = calibrate_hand_eye(
        C,
        Ts,
        config.arrangement,
        config.method,
        T_mount_board,
        camera,
        board,
        corners,
        config.refine,
    )
    alternatives = {}
    names = (["chain"] if T_mount_board is not None else []) + [
        *HAND_EYE_METHODS,
        *ROBOT_WORLD_METHODS,
    ]
    for name in names:
        try:
            alt = calibrate_hand_eye(
                C, Ts, config.arrangement, name, T_mount_board, camera, board, corners, False
            )
        except CalibrationError:
            continue
        alternatives[name] = {
            "median_board_error_m": float(np.median(alt.board_error_m)),
            "max_board_error_m": float(np.max(alt.board_error_m)),
            "median_reprojection_rms_px": float(np.median(alt.reprojection_rms_px)),
            "cam_offset_from_result_m": float(
                np.linalg.norm(alt.T_mount_cam[:3, 3] - result.T_mount_cam[:3, 3])
            ),
        }
    return result, dets, alternatives


def calibrate_system_files(
    paths: Sequence[str],
    Ts_base_link: np.ndarray,
    board: Board,
    config: SystemConfig | None = None,
    camera: CameraModel | None = None,
    T_mount_board: np.ndarray | None = None,
    progress: bool = True,
) -> SystemCalibration:
    """Calibrate the system extrinsics from image files and the arm pose of each.

    Args:
        paths: the images, in the order of Ts_base_link.
        Ts_base_link: (N, 4, 4) wrist link (gripper) pose in the arm base per image [m].
        board: the checkerboard.
        config: options.
        camera: the camera's intrinsics; None calibrates them from these same images.
        T_mount_board: known board pose in its mount (T_link_board for eye-to-hand) [m].
        progress: show progress bars.

    Raises:
        ImageError: unreadable images (all named).
        CalibrationError: pose/image count mismatch, too few views with the board, bad options.
    """
    config = config or SystemConfig()
    paths = [str(p) for p in paths]
    Ts = np.asarray(Ts_base_link, float)
    if len(paths) != len(Ts):
        raise CalibrationError(
            f"{len(paths)} images but {len(Ts)} arm poses; each image needs the arm pose at which "
            f"it was taken (images {paths[0] if paths else '-'} ... {paths[-1] if paths else '-'})"
        )
    if not paths:
        raise CalibrationError("no images: check the glob (quote it so the shell keeps it)")
    cc = config.calib
    found = detect_files(
        paths,
        board,
        workers=cc.workers,
        progress=progress,
        subpix_window_px=cc.subpix_window_px,
        check_grid=cc.check_grid,
    )
    keep = [i for i, d in enumerate(found) if d is not None]
    skipped = tuple(
        (paths[i], f"no {board.cols}x{board.rows} board found")
        for i, d in enumerate(found)
        if d is None
    )
    if len(keep) < config.min_views:
        raise CalibrationError(
            f"the {board.cols}x{board.rows} board is found in {len(keep)} of {len(paths)} "
            f"images, at least {config.min_views} needed"
            + (f"; not found in: {', '.join(p for p, _ in skipped)}" if skipped else "")
            + "; check --pattern (inner corners) and the images"
        )
    dets = [d for d in found if d is not None]
    Ts = Ts[keep]
    rms = None
    if camera is None:
        mono = calibrate_camera(dets, board, cc, "camera")
        camera, rms = mono.camera, mono.rms_px
    else:
        size = check_image_size(dets, "system calibration")
        if size != camera.size:
            raise CalibrationError(
                f"the intrinsics are for {camera.width}x{camera.height} images, the images are "
                f"{size[0]}x{size[1]}; pass the matching calibration"
            )
    result, dets, alts = calibrate_system(dets, Ts, board, camera, config, T_mount_board)
    bad = outlier_views(result.board_error_m, cc)
    outliers = tuple(dets[i].path for i in bad)
    dropped: tuple[str, ...] = ()
    if config.drop_outliers and len(bad):
        idx = [i for i in range(len(dets)) if i not in set(bad.tolist())]
        if len(idx) < config.min_views:
            raise CalibrationError(
                f"dropping {len(bad)} outlier views leaves {len(idx)}, fewer than "
                f"{config.min_views}; calibrate without dropping or take more images"
            )
        dropped = outliers
        result, dets, alts = calibrate_system(
            [dets[i] for i in idx], Ts[idx], board, camera, config, T_mount_board
        )
    return SystemCalibration(
        result=result,
        camera=camera,
        intrinsics_rms_px=rms,
        paths=tuple(d.path for d in dets),
        skipped=skipped,
        outliers=outliers,
        dropped=dropped,
        alternatives=alts,
        corners=tuple(d.corners for d in dets),
    )
