"""Synthetic in-water calibration sets: a checkerboard on the wrist, the arm moving through poses.

The board is carried on an L-bracket off the wrist (`board_mount`), clear of the gripper. For
each view a board pose in front of the cameras is drawn (range, place in the image, tilt, turn),
the arm is steered there by inverse kinematics within its joint limits, and the view is kept
when the whole board is inside both images, not too oblique, and not hidden by the arm (checked
on the renderer's label images). The truth is the rig that rendered the images and the robot
model's camera and board mounts.
"""

from __future__ import annotations

import csv
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import cv2
import numpy as np
from scipy.optimize import OptimizeResult, least_squares
from tqdm import tqdm

from pipevision.calibration.board_images import (
    BoardCamera,
    BoardRig,
    SyntheticSetConfig,
    object_points,
    random_board_pose,
    view_ok,
)
from pipevision.errors import CalibrationError, ImageError
from pipevision.housing import RefractiveRig
from pipevision.robot_protocol import RobotLike
from pipevision.stereo import StereoRig
from pipevision.transforms import invert_T, make_T

if TYPE_CHECKING:
    from pipevision.sim.render.renderer import RenderedPair

__all__ = [
    "SyntheticSet",
    "arm_hides_board",
    "board_mount",
    "plan_arm_poses",
    "render_calibration_set",
    "write_calibration_set",
]

_WRIST = "arm_link_7"


@dataclass(frozen=True)
class SyntheticSet:
    """Rendered views with their truth."""

    left: list[np.ndarray]  # (H, W, 3) uint8 BGR per view
    right: list[np.ndarray]
    q_arm: np.ndarray  # (N, 7) joint angles per view [rad]
    Ts_cam_board: np.ndarray  # (N, 4, 4) true board pose in the left camera
    Ts_base_link: np.ndarray  # (N, 4, 4) true wrist pose in the arm base
    rig: StereoRig  # the rig the images were rendered with
    T_base_cam: np.ndarray  # (4, 4) true left camera pose in the arm base
    T_vehicle_cam: np.ndarray  # (4, 4) true left camera pose in the vehicle
    T_link_board: np.ndarray  # (4, 4) true board pose in the wrist link
    config: SyntheticSetConfig = field(default_factory=SyntheticSetConfig)
    housing: Any = None  # the RefractiveRig (flat ports) the images were rendered through


def board_mount(cfg: SyntheticSetConfig) -> np.ndarray:
    """(4, 4) T_link_board: the board on an L-bracket off the wrist, facing back along it.

    The board's z is the wrist axis (link z) and its centre sits cfg.bracket_m to the side and
    cfg.reach_m beyond the wrist, so the camera sees the printed side past the forearm
    rather than through it.
    """
    centre = np.array([(cfg.cols - 1) * cfg.square_m / 2, (cfg.rows - 1) * cfg.square_m / 2, 0])
    return make_T(np.eye(3), [cfg.bracket_m, 0.0, cfg.reach_m]) @ make_T(np.eye(3), -centre)


def _shape_points(kind: str, size: tuple[float, ...], T: np.ndarray) -> np.ndarray:
    """(M, 3) points on the outline of a box or z-cylinder primitive, in T's outer frame."""
    if kind == "box":
        P = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T * np.array(size) / 2
    else:  # cylinder (radius, length) along z; a sphere is a short cylinder here
        r, h = size[0], size[1] if len(size) > 1 else 2 * size[0]
        a = np.linspace(0.0, 2 * np.pi, 16, endpoint=False)
        ring = np.column_stack([r * np.cos(a), r * np.sin(a)])
        P = np.vstack([np.column_stack([ring, np.full(16, z)]) for z in (-h / 2, h / 2)])
    return P @ T[:3, :3].T + T[:3, 3]


def arm_hides_board(
    robot: RobotLike,
    q: np.ndarray,
    T_cam_board: np.ndarray,
    rig: BoardRig,
    cfg: SyntheticSetConfig,
) -> bool:
    """Whether a robot or vehicle part in front of the board overlaps it in either image.

    A conservative geometric test on the visual primitives (outline points' convex hulls
    against the board outline, rasterised at quarter resolution), cheap enough for planning.
    """
    s = cfg.square_m
    outline = np.array(
        [[-s, -s, 0], [cfg.cols * s, -s, 0], [cfg.cols * s, cfg.rows * s, 0], [-s, cfg.rows * s, 0]]
    )
    B_cam = outline @ T_cam_board[:3, :3].T + T_cam_board[:3, 3]
    n, p0 = T_cam_board[:3, 2], T_cam_board[:3, 3]
    T_cam_vehicle = invert_T(robot.T_vehicle_cam)
    parts = []
    for shape, T_vs in robot.visual_poses(q):
        P = _shape_points(shape.kind, shape.size, T_cam_vehicle @ T_vs)
        if np.any((P - p0) @ n < 0):  # some of it is on the camera side of the board plane
            parts.append(P)
    if not parts:
        return False
    f = 0.25
    for cam, T in ((rig.left, np.eye(4)), (rig.right, rig.T_right_left)):

        def poly(P: np.ndarray, cam: BoardCamera = cam, T: np.ndarray = T) -> np.ndarray | None:
            X = P @ T[:3, :3].T + T[:3, 3]
            X = X[X[:, 2] > 0.02]
            if len(X) == 0:
                return None
            uv = cam.project(X) * f
            return cv2.convexHull(np.clip(uv, -1e4, 1e4).astype(np.float32)).astype(np.int32)

        size = (int(cam.height * f) + 1, int(cam.width * f) + 1)
        board_mask = np.zeros(size, np.uint8)
        hull = poly(B_cam)
        if hull is None:
            return True
        cv2.fillConvexPoly(board_mask, hull, 1)
        for P in parts:
            part_mask = np.zeros(size, np.uint8)
            h = poly(P)
            if h is not None:
                cv2.fillConvexPoly(part_mask, h, 1)
                if np.any(part_mask & board_mask):
                    return True
    return False


def _ik(
    robot: RobotLike, T_cam_target: np.ndarray, T_link_board: np.ndarray, q0: np.ndarray
) -> OptimizeResult:
    T_cam_base = invert_T(robot.T_base_cam)

    def res(q: np.ndarray) -> np.ndarray:
        T = T_cam_base @ robot.link_pose(q, _WRIST, frame="base") @ T_link_board
        dR = cv2.Rodrigues(T_cam_target[:3, :3].T @ T[:3, :3])[0].ravel()
        return np.concatenate([T[:3, 3] - T_cam_target[:3, 3], 0.3 * dR])

    lo, hi = robot.q_min + 0.05, robot.q_max - 0.05
    return least_squares(res, np.clip(q0, lo, hi), bounds=(lo, hi), max_nfev=60)


def plan_arm_poses(
    robot: RobotLike, rig: BoardRig, cfg: SyntheticSetConfig, n: int, rng: np.random.Generator
) -> list[np.ndarray]:
    """Up to `n` arm joint states putting the board in good view of both cameras.

    `rig`: a StereoRig, or a RefractiveRig (cameras behind flat ports).
    """
    T_link_board = board_mount(cfg)
    T_cam_base = invert_T(robot.T_base_cam)
    seeds: list[np.ndarray] = []
    out: list[np.ndarray] = []
    for _ in range(40 * n):
        if len(out) >= n:
            break
        target = random_board_pose(rng, rig, cfg)
        starts = seeds[-3:] + [rng.uniform(robot.q_min, robot.q_max)]
        for q0 in starts:
            sol = _ik(robot, target, T_link_board, q0)
            T = T_cam_base @ robot.link_pose(sol.x, _WRIST, frame="base") @ T_link_board
            if view_ok(T, rig, cfg) and not arm_hides_board(robot, sol.x, T, rig, cfg):
                out.append(sol.x)
                seeds.append(sol.x)
                break
    return out


def _unoccluded(
    pair: RenderedPair,
    T_cam_board: np.ndarray,
    cfg: SyntheticSetConfig,
    geometry: BoardRig | None = None,
) -> bool:
    """Every corner (and its 5x5 neighbourhood) shows the board in both label images.

    `geometry` projects the corners (a RefractiveRig behind ports); None: the pair's rig.
    """
    P_cam = object_points(cfg) @ T_cam_board[:3, :3].T + T_cam_board[:3, 3]
    from pipevision.sim.render.truth import LABEL_BOARD

    geo = pair.rig if geometry is None else geometry
    for cam, T, truth in (
        (geo.left, np.eye(4), pair.truth.left),
        (geo.right, geo.T_right_left, pair.truth.right),
    ):
        uv = np.rint(cam.project(P_cam @ T[:3, :3].T + T[:3, 3])).astype(int)
        for du in (-2, 0, 2):
            for dv in (-2, 0, 2):
                u = np.clip(uv[:, 0] + du, 0, cam.width - 1)
                v = np.clip(uv[:, 1] + dv, 0, cam.height - 1)
                if np.any(truth.labels[v, u] != LABEL_BOARD):
                    return False
    return True


def render_calibration_set(
    cfg: SyntheticSetConfig | None = None,
    rig: StereoRig | None = None,
    robot: RobotLike | None = None,
    progress: bool = False,
    housing: RefractiveRig | None = None,
) -> SyntheticSet:
    """Plan arm poses, render each view and keep cfg.n_views unoccluded ones.

    Args:
        cfg: the set's parameters.
        rig: the stereo rig to render with (default: calib/sim scaled by cfg.scale; with a
            housing, its lenses).
        robot: the robot model (default: the packaged URDF).
        progress: show a progress bar.
        housing: a `pipevision.housing.RefractiveRig` at full resolution: render through its
            flat ports (scaled by cfg.scale), plan the views with its projection.

    Raises:
        CalibrationError: fewer than cfg.n_views good views could be planned.
    """
    from pipevision.calib_files import load_stereo
    from pipevision.robot import RobotModel
    from pipevision.sim.render.files import DEFAULT_CALIB
    from pipevision.sim.render.renderer import Renderer
    from pipevision.sim.render.scene import Board, Scene, vehicle_pose

    cfg = cfg or SyntheticSetConfig()
    robot = robot or RobotModel.load()
    if housing is not None:
        housing = housing.scaled(cfg.scale)
        rig = housing.lens_rig()
    rig = rig or load_stereo(DEFAULT_CALIB).scaled(cfg.scale)
    geometry = rig if housing is None else housing
    rng = np.random.default_rng(cfg.seed)
    qs = plan_arm_poses(robot, geometry, cfg, 2 * cfg.n_views, rng)
    T_link_board = board_mount(cfg)
    board = Board(cfg.cols, cfg.rows, cfg.square_m, T_link_board, link=_WRIST)
    renderer = Renderer(rig, cfg.condition, robot=robot, housing=housing)
    T_world_vehicle = vehicle_pose(0.0, 0.0, cfg.depth_m, 0.0)
    left: list[np.ndarray] = []
    right: list[np.ndarray] = []
    kept: list[np.ndarray] = []
    Ts_cb: list[np.ndarray] = []
    Ts_bl: list[np.ndarray] = []
    bar = tqdm(total=cfg.n_views, desc="render", disable=not progress, leave=False)
    for i, q in enumerate(qs):
        if len(kept) == cfg.n_views:
            break
        scene = Scene(boards=(board,), q_arm=q, T_world_vehicle=T_world_vehicle)
        pair = renderer.render(scene, seed=cfg.seed * 1000 + i)
        T_cb = pair.truth.T_cam_boards[0]
        if not _unoccluded(pair, T_cb, cfg, geometry):
            continue
        left.append(pair.left)
        right.append(pair.right)
        kept.append(q)
        Ts_cb.append(T_cb)
        Ts_bl.append(robot.link_pose(q, _WRIST, frame="base"))
        bar.update()
    bar.close()
    if len(kept) < cfg.n_views:
        raise CalibrationError(
            f"only {len(kept)} of {cfg.n_views} synthetic views could be planned unoccluded; "
            "widen range_m or max_tilt_deg"
        )
    return SyntheticSet(
        left=left,
        right=right,
        q_arm=np.array(kept),
        Ts_cam_board=np.array(Ts_cb),
        Ts_base_link=np.array(Ts_bl),
        rig=rig,
        T_base_cam=robot.T_base_cam.copy(),
        T_vehicle_cam=robot.T_vehicle_cam.copy(),
        T_link_board=T_link_board,
        config=cfg,
        housing=housing,
    )


def write_calibration_set(s: SyntheticSet, folder: str | Path) -> Path:
    """Write left_NN.png, right_NN.png, joints.csv, board_transform.txt and truth.json."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    names = []
    for i, (lft, rgt) in enumerate(zip(s.left, s.right, strict=True)):
        for side, img in (("left", lft), ("right", rgt)):
            path = folder / f"{side}_{i:02d}.png"
            if not cv2.imwrite(str(path), img):
                raise ImageError(f"could not write {path}")
        names.append(f"left_{i:02d}.png")
    with open(folder / "joints.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["image", *[f"q{j + 1}" for j in range(s.q_arm.shape[1])]])
        for name, q in zip(names, s.q_arm, strict=True):
            w.writerow([name, *[repr(float(x)) for x in q]])
    np.savetxt(folder / "board_transform.txt", s.T_link_board, fmt="%.12f")
    truth = {
        "board": {"cols": s.config.cols, "rows": s.config.rows, "square_m": s.config.square_m},
        "K_left": s.rig.left.K.tolist(),
        "D_left": s.rig.left.D.tolist(),
        "K_right": s.rig.right.K.tolist(),
        "D_right": s.rig.right.D.tolist(),
        "T_right_left": s.rig.T_right_left.tolist(),
        "T_base_cam": s.T_base_cam.tolist(),
        "T_vehicle_cam": s.T_vehicle_cam.tolist(),
        "T_link_board": s.T_link_board.tolist(),
        "Ts_cam_board": s.Ts_cam_board.tolist(),
    }
    (folder / "truth.json").write_text(json.dumps(truth, indent=1))
    return folder
