"""Hand-eye solvers: the camera and the board relative to a robot from board views and arm poses.

One formulation serves both arrangements. With C_i = T_cam_board in view i and H_i an arm pose,

    C_i = Z @ H_i @ W

- eye-to-hand (MARIS: camera on the vehicle, board on the wrist): H_i = T_base_link_i,
  Z = T_cam_base, W = T_link_board;
- eye-in-hand (camera on the wrist, board fixed in the world): H_i = T_link_base_i,
  Z = T_cam_link, W = T_base_board.

`T_mount_cam` = inv(Z) is the camera in the frame it is rigidly fixed to, `T_mount_board` = W the
board in its own. With W known (the paper's "6Tk"), each view gives inv(Z) = H_i W inv(C_i)
(bT6 6Tk inv(cTk)); those are averaged (chordal mean of rotations, mean of translations). With W
unknown, OpenCV's hand-eye (AX = XB) or robot-world hand-eye (AX = ZB) solvers give the start.
Either way a final least-squares fit of all corners' reprojection errors refines the result.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TypeVar

import cv2
import numpy as np
from scipy.optimize import least_squares

from pipevision.calibration.corners import Board, symmetries
from pipevision.camera import CameraModel
from pipevision.errors import CalibrationError
from pipevision.transforms import invert_T, make_T, rotation_angle

HAND_EYE_METHODS = {
    "tsai": cv2.CALIB_HAND_EYE_TSAI,
    "park": cv2.CALIB_HAND_EYE_PARK,
    "horaud": cv2.CALIB_HAND_EYE_HORAUD,
    "andreff": cv2.CALIB_HAND_EYE_ANDREFF,
    "daniilidis": cv2.CALIB_HAND_EYE_DANIILIDIS,
}
ROBOT_WORLD_METHODS = {
    "shah": cv2.CALIB_ROBOT_WORLD_HAND_EYE_SHAH,
    "li": cv2.CALIB_ROBOT_WORLD_HAND_EYE_LI,
}
METHODS = ("chain", *HAND_EYE_METHODS, *ROBOT_WORLD_METHODS)
ARRANGEMENTS = ("eye-to-hand", "eye-in-hand")


@dataclass(frozen=True)
class HandEyeResult:
    """The camera and board poses of a hand-eye calibration, and how well they fit."""

    arrangement: str  # "eye-to-hand" or "eye-in-hand"
    method: str  # the initial solver: "chain" or an entry of HAND_EYE/ROBOT_WORLD_METHODS
    T_mount_cam: np.ndarray  # (4, 4) camera in its mount: T_base_cam / T_link_cam
    T_mount_board: np.ndarray  # (4, 4) board in its mount: T_link_board / T_base_board
    board_error_m: np.ndarray  # (N,) per view: board centre, camera-seen vs kinematic [m]
    board_angle_rad: np.ndarray  # (N,) per view: the same for the board orientation [rad]
    board_spread_m: np.ndarray  # (N,) per view: board centre from the mean over views [m]
    reprojection_rms_px: np.ndarray  # (N,) per view RMS corner reprojection error [px]
    refined: bool  # the reprojection refinement ran
    std_rotvec_rad: np.ndarray  # (3,) standard deviation of T_mount_cam's rotation vector [rad]
    std_t_m: np.ndarray  # (3,) standard deviation of T_mount_cam's translation [m] (nan unrefined)


def average_poses(Ts: np.ndarray) -> np.ndarray:
    """The mean of (N, 4, 4) rigid transforms: chordal L2 mean rotation, mean translation."""
    Ts = np.asarray(Ts, float)
    U, _, Vt = np.linalg.svd(Ts[:, :3, :3].sum(axis=0))
    R = U @ np.diag([1.0, 1.0, np.linalg.det(U @ Vt)]) @ Vt
    return make_T(R, Ts[:, :3, 3].mean(axis=0))


def arm_motion(Ts_base_link: np.ndarray, arrangement: str) -> np.ndarray:
    """(N, 4, 4) H_i of the formulation: T_base_link_i (eye-to-hand) or its inverse."""
    if arrangement not in ARRANGEMENTS:
        raise CalibrationError(f"arrangement must be one of {ARRANGEMENTS}, got {arrangement!r}")
    Ts = np.asarray(Ts_base_link, float)
    return Ts if arrangement == "eye-to-hand" else np.stack([invert_T(T) for T in Ts])


def consistent_labels(
    Ts_cam_board: np.ndarray, Ts_base_link: np.ndarray, board: Board
) -> list[int]:
    """Choose each view's corner labelling so that all views agree on the board frame.

    A board whose grid is symmetric (see corners.symmetries) can be labelled from either end,
    which hand-eye calibration cannot tolerate. Camera motion C_i inv(C_j) and arm motion
    H_i inv(H_j) are conjugate, so their rotation angles are equal for every pair of views;
    the labelling of each view is chosen to make them so (it does not depend on the
    arrangement: both H_i and its inverse give the same angles).

    Returns:
        Per view, an index into symmetries(board) to apply to that view's detection.
    """
    syms = symmetries(board)
    R_c = np.asarray(Ts_cam_board, float)[:, :3, :3]
    R_h = np.asarray(Ts_base_link, float)[:, :3, :3]
    n, m = len(R_c), len(syms)
    R_f = [s.T_board_board[:3, :3] for s in syms]
    theta_h = np.array([[rotation_angle(R_h[i], R_h[j]) for j in range(n)] for i in range(n)])
    # cost[i, a, j, b]: |angle(C_i F_a (C_j F_b)^-1) - angle(H_i H_j^-1)|
    Rcf = np.array([[R_c[i] @ R_f[a] for a in range(m)] for i in range(n)])
    cost = np.zeros((n, m, n, m))
    for a in range(m):
        for b in range(m):
            rel = np.einsum("ikl,jml->ijkm", Rcf[:, a], Rcf[:, b])
            c = np.clip((np.trace(rel, axis1=2, axis2=3) - 1.0) / 2.0, -1.0, 1.0)
            cost[:, a, :, b] = np.abs(np.arccos(c) - theta_h)
    best, best_cost = [0] * n, np.inf
    for ref in range(n):  # each view as the reference, labelled as detected
        lab = [int(np.argmin(cost[ref, 0, j, :])) for j in range(n)]
        lab[ref] = 0
        for _ in range(5):  # coordinate descent against all the other views
            changed = False
            for j in range(n):
                scores = [sum(cost[i, lab[i], j, b] for i in range(n) if i != j) for b in range(m)]
                b = int(np.argmin(scores))
                changed |= b != lab[j]
                lab[j] = b
            if not changed:
                break
        total = sum(cost[i, lab[i], j, lab[j]] for i in range(n) for j in range(n))
        if total < best_cost:
            best, best_cost = lab, total
    return best


def solve_chain(Ts_cam_board: np.ndarray, H: np.ndarray, T_mount_board: np.ndarray) -> np.ndarray:
    """T_mount_cam from a known board mount: the mean over views of H_i W inv(C_i)."""
    per_view = np.stack(
        [h @ T_mount_board @ invert_T(c) for h, c in zip(H, Ts_cam_board, strict=True)]
    )
    return average_poses(per_view)


def solve_hand_eye(
    Ts_cam_board: np.ndarray, H: np.ndarray, method: str
) -> tuple[np.ndarray, np.ndarray]:
    """(T_mount_cam, T_mount_board) with an OpenCV solver, W then averaged over the views."""
    C = np.asarray(Ts_cam_board, float)
    R_c = [c[:3, :3] for c in C]
    t_c = [c[:3, 3].reshape(3, 1) for c in C]
    try:
        if method in HAND_EYE_METHODS:
            Hi = [invert_T(h) for h in H]
            R, t = cv2.calibrateHandEye(
                [h[:3, :3] for h in Hi],
                [h[:3, 3].reshape(3, 1) for h in Hi],
                R_c,
                t_c,
                method=HAND_EYE_METHODS[method],
            )
            T_mount_cam = make_T(R, t.ravel())
            W = average_poses(
                np.stack([invert_T(h) @ T_mount_cam @ c for h, c in zip(H, C, strict=True)])
            )
            return T_mount_cam, W
        if method in ROBOT_WORLD_METHODS:
            R_wz, t_wz, R_z, t_z = cv2.calibrateRobotWorldHandEye(
                R_c,
                t_c,
                [h[:3, :3] for h in H],
                [h[:3, 3].reshape(3, 1) for h in H],
                method=ROBOT_WORLD_METHODS[method],
            )
            Z = make_T(R_z, t_z.ravel())
            return invert_T(Z), invert_T(make_T(R_wz, t_wz.ravel()))
    except cv2.error as err:
        raise CalibrationError(f"OpenCV hand-eye solver {method!r} failed: {err}") from err
    raise CalibrationError(f"unknown hand-eye method {method!r}; expected one of {METHODS}")


_Answer = TypeVar("_Answer", bound=tuple[np.ndarray, ...])
NO_FIT = (
    "the arm poses do not fit the board views: are the joint angles in degrees (they must be "
    "radians), the poses in another unit (--poses-unit) or convention (--poses-convention)?"
)


def _no_answer_is_an_error(solve: Callable[[], _Answer], what: str) -> _Answer:
    """The solver's answer, or a CalibrationError naming the likely cause when it has none."""
    try:
        out = solve()
    except np.linalg.LinAlgError as err:
        raise CalibrationError(f"hand-eye {what} found no answer ({err}): {NO_FIT}") from err
    if not all(np.all(np.isfinite(a)) for a in out[:2]):
        raise CalibrationError(f"hand-eye {what} gave a non-finite answer: {NO_FIT}")
    return out


def _pose_vec(T: np.ndarray) -> np.ndarray:
    return np.concatenate([cv2.Rodrigues(T[:3, :3])[0].ravel(), T[:3, 3]])


def _vec_pose(v: np.ndarray) -> np.ndarray:
    return make_T(cv2.Rodrigues(np.asarray(v[:3], float))[0], v[3:6])


def refine(
    corners: Sequence[np.ndarray],
    H: np.ndarray,
    camera: CameraModel,
    board: Board,
    T_mount_cam: np.ndarray,
    T_mount_board: np.ndarray,
    fix_board: bool,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Least-squares refinement of X = T_mount_cam (and W unless fixed) on reprojection errors.

    The maximum-likelihood estimate when the arm kinematics are exact and the corner noise is
    Gaussian; a Huber loss (1 px) keeps a few bad corners from pulling it.

    Returns:
        (T_mount_cam, T_mount_board, (6,) standard deviations of X: rotation vector [rad] and
        translation [m]; see _cluster_std).
    """
    obj = board.object_points().astype(float)
    uv = np.concatenate([np.asarray(c, float).reshape(-1, 2) for c in corners])
    K, D = camera.K, camera.D

    def residuals(x: np.ndarray) -> np.ndarray:
        Z = invert_T(_vec_pose(x[:6]))
        W = T_mount_board if fix_board else _vec_pose(x[6:])
        out = []
        for h in H:
            C = Z @ h @ W
            p, _ = cv2.projectPoints(obj, cv2.Rodrigues(C[:3, :3])[0], C[:3, 3], K, D)
            out.append(p.reshape(-1, 2))
        return (np.concatenate(out) - uv).ravel()

    x0 = _pose_vec(T_mount_cam)
    if not fix_board:
        x0 = np.concatenate([x0, _pose_vec(T_mount_board)])
    sol = least_squares(residuals, x0, loss="huber", f_scale=1.0, x_scale="jac", max_nfev=200)
    std = _cluster_std(sol.jac, sol.fun, len(H))

    X = _vec_pose(sol.x[:6])
    W = T_mount_board if fix_board else _vec_pose(sol.x[6:])
    return X, W, std


def _cluster_std(J: np.ndarray, r: np.ndarray, n_views: int) -> np.ndarray:
    """(6,) standard deviations of the first 6 parameters, clustered by view.

    The sandwich covariance (J^T J)^-1 (sum_v J_v^T r_v r_v^T J_v) (J^T J)^-1 with one cluster
    per view: arm pose errors move all corners of a view together, so treating the corners
    as independent would claim far too small an uncertainty.
    """
    try:
        bread = np.linalg.inv(J.T @ J)
    except np.linalg.LinAlgError:
        return np.full(6, np.inf)
    meat = np.zeros_like(bread)
    for Jv, rv in zip(np.split(J, n_views), np.split(r, n_views), strict=True):
        g = Jv.T @ rv
        meat += np.outer(g, g)
    cov = bread @ meat @ bread * n_views / max(n_views - 1, 1)  # CR1 small-sample factor
    return np.sqrt(np.clip(np.diag(cov)[:6], 0.0, None))


def calibrate_hand_eye(
    Ts_cam_board: np.ndarray,
    Ts_base_link: np.ndarray,
    arrangement: str = "eye-to-hand",
    method: str = "park",
    T_mount_board: np.ndarray | None = None,
    camera: CameraModel | None = None,
    board: Board | None = None,
    corners: Sequence[np.ndarray] | None = None,
    refine_fit: bool = True,
) -> HandEyeResult:
    """Solve the hand-eye problem C_i = Z H_i W and report how consistent the views are.

    Args:
        Ts_cam_board: (N, 4, 4) board poses in the camera, labelled consistently
            (see consistent_labels).
        Ts_base_link: (N, 4, 4) wrist (or gripper) link poses in the arm base [m].
        arrangement: "eye-to-hand" (camera fixed, board on the wrist) or "eye-in-hand".
        method: "chain" (needs T_mount_board), a HAND_EYE_METHODS or ROBOT_WORLD_METHODS key.
        T_mount_board: (4, 4) known board pose in its mount (T_link_board for eye-to-hand).
        camera: the intrinsics (for the reprojection errors and the refinement).
        board: the checkerboard (same).
        corners: (N, n, 2) detected corners [px], labelled like Ts_cam_board; with camera and
            board, the reprojection errors are reported (and refined on, see refine_fit).
        refine_fit: refine the solution on the corners' reprojection error.

    Returns:
        The result with per-view consistency figures.
    """
    C = np.asarray(Ts_cam_board, float)
    H = arm_motion(Ts_base_link, arrangement)
    if C.shape != H.shape or C.ndim != 3 or C.shape[1:] != (4, 4):
        raise CalibrationError(
            f"need matching (N, 4, 4) board and arm poses, got {C.shape} and {H.shape}"
        )
    if len(C) < 3:
        raise CalibrationError(f"hand-eye needs at least 3 views, got {len(C)}")
    if method == "chain":
        if T_mount_board is None:
            raise CalibrationError(
                "method 'chain' needs the board-to-wrist transform (T_link_board); pass it or "
                f"use a hand-eye method: {', '.join(METHODS[1:])}"
            )
        W = np.asarray(T_mount_board, float)
        X = solve_chain(C, H, W)
    else:
        X, W = _no_answer_is_an_error(lambda: solve_hand_eye(C, H, method), method)
        if T_mount_board is not None:
            W = np.asarray(T_mount_board, float)
    std = np.full(6, np.nan)
    refined = refine_fit and camera is not None and board is not None and corners is not None
    if refined:
        assert camera is not None and board is not None and corners is not None
        X, W, std = _no_answer_is_an_error(
            lambda: refine(corners, H, camera, board, X, W, fix_board=T_mount_board is not None),
            "the refinement",
        )
    return _evaluate(arrangement, method, X, W, C, H, camera, board, corners, refined, std)


def _evaluate(
    arrangement: str,
    method: str,
    X: np.ndarray,
    W: np.ndarray,
    C: np.ndarray,
    H: np.ndarray,
    camera: CameraModel | None,
    board: Board | None,
    corners: Sequence[np.ndarray] | None,
    refined: bool,
    std: np.ndarray,
) -> HandEyeResult:
    seen = np.stack([invert_T(h) @ X @ c for h, c in zip(H, C, strict=True)])  # W per view
    # the board centre (its origin without a board), which no relabelling of the grid moves
    c_b = np.zeros(3) if board is None else board.object_points().astype(float).mean(axis=0)
    p_seen = seen[:, :3, :3] @ c_b + seen[:, :3, 3]
    err = np.linalg.norm(p_seen - (W[:3, :3] @ c_b + W[:3, 3]), axis=1)
    ang = np.array([rotation_angle(s[:3, :3], W[:3, :3]) for s in seen])
    spread = np.linalg.norm(p_seen - p_seen.mean(axis=0), axis=1)
    rms = np.full(len(C), np.nan)
    if camera is not None and board is not None and corners is not None:
        obj = board.object_points().astype(float)
        Z = invert_T(X)
        for i, (h, uv) in enumerate(zip(H, corners, strict=True)):
            Ci = Z @ h @ W
            p = camera.project(obj @ Ci[:3, :3].T + Ci[:3, 3])
            rms[i] = np.sqrt(np.mean(np.sum((p - np.asarray(uv).reshape(-1, 2)) ** 2, axis=1)))
    return HandEyeResult(
        arrangement=arrangement,
        method=method,
        T_mount_cam=X,
        T_mount_board=W,
        board_error_m=err,
        board_angle_rad=ang,
        board_spread_m=spread,
        reprojection_rms_px=rms,
        refined=refined,
        std_rotvec_rad=std[:3],
        std_t_m=std[3:],
    )
