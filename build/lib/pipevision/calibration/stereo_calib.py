"""Stereo calibration from checkerboard image pairs: pairing, detection, per-camera then stereo."""

from __future__ import annotations

import filecmp
import os
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from pipevision.calibration.corners import Board, Detection, align_to, detect_files
from pipevision.calibration.intrinsics import (
    CalibConfig,
    MonoCalibration,
    calibrate_camera,
    outlier_views,
)
from pipevision.camera import CameraModel
from pipevision.errors import CalibrationError
from pipevision.stereo import StereoRig
from pipevision.transforms import make_T

_CRITERIA = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 200, 1e-10)
# A stereo rig calibrated with a shorter baseline than this is taken for one camera's images
# passed as both left and right (a real rig has centimetres): refuse it.
MIN_BASELINE_M = 1e-3


@dataclass(frozen=True)
class StereoCalibration:
    """A stereo rig calibrated from checkerboard pairs, with what it took to get there."""

    rig: StereoRig  # the result (T_right_left maps left-camera points into the right camera)
    rms_px: float  # stereo RMS reprojection error over both images of all used pairs [px]
    per_view_rms_px: np.ndarray  # (N, 2) stereo RMS error of each used pair, left and right
    left: MonoCalibration  # per-camera calibration of the used left images
    right: MonoCalibration  # per-camera calibration of the used right images
    pairs: tuple[tuple[str, str], ...]  # the N used (left, right) files
    skipped: tuple[tuple[str, str, str], ...]  # (left, right, why) of pairs without a board
    outliers: tuple[tuple[str, str], ...]  # pairs with an error far above the rest
    dropped: tuple[tuple[str, str], ...]  # outlier pairs left out of the result
    corners_left: tuple[np.ndarray, ...]  # (54, 2) ... corners of every pair found [px]
    corners_right: tuple[np.ndarray, ...]


def _pair_key(paths: Sequence[str]) -> list[str]:
    """What is left of each file name (without extension) once the common prefix is removed."""
    names = [os.path.splitext(os.path.basename(p))[0] for p in paths]
    prefix = os.path.commonprefix(names) if len(names) > 1 else ""
    # keep digits that belong to the index: "left01", "left02" share "left0" but not the index
    while prefix and prefix[-1].isdigit():
        prefix = prefix[:-1]
    return [n[len(prefix) :] for n in names]


def pair_files(left: Sequence[str], right: Sequence[str]) -> list[tuple[str, str]]:
    """Pair left and right image files by the part of their names that differs (01.jpg...).

    Both lists are sorted; files whose name suffixes match are paired. With equal counts and
    suffixes that do not match (say "L_0001.png" and "cam1_0001.png" after different prefixes),
    files are paired in sorted order.

    Raises:
        CalibrationError: no images, or the counts differ (naming the files without a partner).
    """
    left, right = sorted(left), sorted(right)
    if not left or not right:
        raise CalibrationError(
            f"no images: {len(left)} left and {len(right)} right files matched; check the globs "
            "(quote them so the shell does not expand them)"
        )
    kl, kr = _pair_key(left), _pair_key(right)
    if len(set(kl)) == len(kl) and len(set(kr)) == len(kr) and set(kl) & set(kr):
        by_l, by_r = dict(zip(kl, left, strict=True)), dict(zip(kr, right, strict=True))
        lonely = [by_l[k] for k in kl if k not in by_r] + [by_r[k] for k in kr if k not in by_l]
        if lonely:
            raise CalibrationError(
                f"{len(left)} left and {len(right)} right images; without a partner: "
                f"{', '.join(lonely)}; remove them or add the missing images"
            )
        return [(by_l[k], by_r[k]) for k in kl]
    if len(left) != len(right):
        raise CalibrationError(
            f"{len(left)} left images but {len(right)} right images (left: {left[0]} ... "
            f"{left[-1]}, right: {right[0]} ... {right[-1]}); each left image needs its right one"
        )
    return list(zip(left, right, strict=True))


def check_distinct_views(pairs: Sequence[tuple[str, str]]) -> None:
    """Raise CalibrationError when a pair's left and right are one file or identical copies."""
    same = [
        (lp, rp)
        for lp, rp in pairs
        if os.path.exists(lp) and os.path.exists(rp) and filecmp.cmp(lp, rp, shallow=False)
    ]
    if same:
        shown = "; ".join(f"{lp} = {rp}" for lp, rp in same[:3])
        more = f" (and {len(same) - 3} more)" if len(same) > 3 else ""
        raise CalibrationError(
            f"{len(same)} of {len(pairs)} pairs have identical left and right images: "
            f"{shown}{more}; a stereo calibration needs the two cameras' views: check the "
            "left and right globs"
        )


def check_baseline(
    baseline_m: float, left: Sequence[Detection], right: Sequence[Detection]
) -> None:
    """Raise CalibrationError when a calibrated baseline is below MIN_BASELINE_M."""
    if not baseline_m >= MIN_BASELINE_M:
        raise CalibrationError(
            f"the calibrated baseline is {baseline_m * 1e3:.3g} mm, below "
            f"{MIN_BASELINE_M * 1e3:g} mm: the left and right images ({left[0].path}, "
            f"{right[0].path}, ...) show nearly identical views, as when one camera's images "
            "are passed for both; check the left and right globs (and --square, in metres)"
        )


def stereo_calibrate(
    left: Sequence[Detection], right: Sequence[Detection], board: Board, config: CalibConfig
) -> tuple[StereoRig, float, np.ndarray, MonoCalibration, MonoCalibration]:
    """Calibrate each camera, then the pair (cv2.stereoCalibrateExtended).

    Args:
        left: detections in the left images.
        right: detections of the same views in the right images, labelled like `left`.
        board: the checkerboard.
        config: model and solver options.

    Returns:
        (rig, stereo RMS [px], (N, 2) per-view RMS [px], left mono, right mono).
    """
    mono_l = calibrate_camera(left, board, config, "left")
    mono_r = calibrate_camera(right, board, config, "right")
    obj = [board.object_points()] * len(left)
    img_l = [d.corners.reshape(-1, 1, 2) for d in left]
    img_r = [d.corners.reshape(-1, 1, 2) for d in right]
    flags = config.flags | (
        cv2.CALIB_FIX_INTRINSIC if config.fix_intrinsics else cv2.CALIB_USE_INTRINSIC_GUESS
    )
    try:
        out = cv2.stereoCalibrateExtended(
            obj,
            img_l,
            img_r,
            mono_l.camera.K.copy(),
            _cv_dist(mono_l.camera),
            mono_r.camera.K.copy(),
            _cv_dist(mono_r.camera),
            mono_l.camera.size,
            np.eye(3),
            np.zeros((3, 1)),
            flags=flags,
            criteria=_CRITERIA,
        )
    except cv2.error as err:
        raise CalibrationError(f"OpenCV stereoCalibrate failed: {err}") from err
    rms, K1, D1, K2, D2, R, T = out[:7]
    check_baseline(float(np.linalg.norm(T)), left, right)
    per_view = np.asarray(out[11], float).reshape(-1, 2)
    n_d = mono_l.camera.D.size
    cam_l = CameraModel(
        *mono_l.camera.size, K1, np.ravel(D1)[:n_d], config.distortion_model, "left"
    )
    cam_r = CameraModel(
        *mono_r.camera.size, K2, np.ravel(D2)[:n_d], config.distortion_model, "right"
    )
    rig = StereoRig(cam_l, cam_r, make_T(R, np.ravel(T)))
    return rig, float(rms), per_view, mono_l, mono_r


def _cv_dist(camera: CameraModel) -> np.ndarray:
    return np.asarray(camera.D, float).reshape(1, -1).copy()


def calibrate_stereo_files(
    left_paths: Sequence[str],
    right_paths: Sequence[str],
    board: Board,
    config: CalibConfig | None = None,
    progress: bool = True,
) -> StereoCalibration:
    """Calibrate a stereo rig from left and right checkerboard image files.

    Pairs the files, finds the board in every image, skips (and lists) pairs where it is not
    found in both, calibrates each camera and then the pair, flags views with an error far
    above the rest and, with config.drop_outliers, recalibrates without them.

    Raises:
        ImageError: an image cannot be read (all such files are named).
        CalibrationError: mismatched file lists, too few usable pairs, a solver failure, or
            identical left and right views (the same files, or a baseline below 1 mm).
    """
    config = config or CalibConfig()
    pairs = pair_files(left_paths, right_paths)
    check_distinct_views(pairs)
    flat = [p for pair in pairs for p in pair]
    dets = detect_files(
        flat,
        board,
        workers=config.workers,
        progress=progress,
        subpix_window_px=config.subpix_window_px,
        check_grid=config.check_grid,
    )
    used, skipped, dl, dr = [], [], [], []
    for i, (lp, rp) in enumerate(pairs):
        a, b = dets[2 * i], dets[2 * i + 1]
        if a is None or b is None:
            where = "both images" if a is None and b is None else ("left" if a is None else "right")
            skipped.append((lp, rp, f"no {board.cols}x{board.rows} board found in {where}"))
            continue
        used.append((lp, rp))
        dl.append(a)
        dr.append(align_to(b, a, board))
    if len(used) < config.min_views:
        if not used:
            raise CalibrationError(
                f"the {board.cols}x{board.rows} inner-corner board was not found in any of "
                f"{len(pairs)} pairs ({pairs[0][0]} ... {pairs[-1][1]}); check --pattern "
                "(inner corners, not squares: a board of 10x7 squares is 9x6) and the images"
            )
        raise CalibrationError(
            f"only {len(used)} of {len(pairs)} pairs show the board in both images, at least "
            f"{config.min_views} needed; pairs without it: "
            + "; ".join(f"{lp}, {rp} ({why})" for lp, rp, why in skipped)
        )
    rig, rms, per_view, mono_l, mono_r = stereo_calibrate(dl, dr, board, config)
    bad = set(outlier_views(per_view.max(axis=1), config).tolist())
    bad |= set(outlier_views(mono_l.per_view_rms_px, config).tolist())
    bad |= set(outlier_views(mono_r.per_view_rms_px, config).tolist())
    outliers = tuple(used[i] for i in sorted(bad))
    dropped: tuple[tuple[str, str], ...] = ()
    if config.drop_outliers and bad:
        keep = [i for i in range(len(used)) if i not in bad]
        if len(keep) < config.min_views:
            raise CalibrationError(
                f"dropping {len(bad)} outlier pairs leaves {len(keep)}, fewer than "
                f"{config.min_views}; calibrate without dropping or take more images"
            )
        dropped = outliers
        used = [used[i] for i in keep]
        dl = [dl[i] for i in keep]
        dr = [dr[i] for i in keep]
        rig, rms, per_view, mono_l, mono_r = stereo_calibrate(dl, dr, board, config)
    return StereoCalibration(
        rig=rig,
        rms_px=rms,
        per_view_rms_px=per_view,
        left=mono_l,
        right=mono_r,
        pairs=tuple(used),
        skipped=tuple(skipped),
        outliers=outliers,
        dropped=dropped,
        corners_left=tuple(d.corners for d in dl),
        corners_right=tuple(d.corners for d in dr),
    )
