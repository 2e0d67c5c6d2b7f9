"""Arm mask reprojection: where the arm is in each image, from its joint state.

MARIS projected boxes around the arm links with each camera's P and filled their convex hulls.
Here every collision primitive of the URDF (box, cylinder, sphere; already 5 mm larger than the
visual solids) is inflated by a safety margin, replaced by a circumscribing convex polyhedron,
clipped by the plane z = z_near in front of the camera (a link reaching behind the camera would
otherwise project to nonsense), projected to normalised coordinates, where a convex solid's
image is the convex hull of its vertices' images, clipped to the field of view, densely
re-sampled along its outline, lens-distorted and filled. The mask is then dilated by a margin
in pixels. The same polygons serve any resolution (`CameraModel.scaled`).

Frames: the joint state gives T_base_shape through the robot model; the camera-to-arm-base
extrinsics T_base_cam (left camera in the arm base) place the left camera; T_cam_camx places
another camera (the right one: `StereoRig.T_left_right`) in `cam`.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from pipevision.camera import CameraModel
from pipevision.errors import ConfigError
from pipevision.projection import convex_outline, fill_outlines, fov_box
from pipevision.robot_protocol import RobotLike
from pipevision.transforms import check_T, invert_T


@dataclass(frozen=True)
class ArmMaskConfig:
    """Safety margins and polyhedron resolution of the arm mask."""

    margin_m: float = 0.01  # grow every primitive by this in 3D [m]
    margin_px: float = 4.0  # then dilate the mask by this, at full resolution [px]
    cylinder_sides: int = 16  # sides of the prism circumscribing a cylinder
    include_vehicle: bool = False  # mask the vehicle's own hull shapes too
    z_near_m: float = 0.02  # clip solids at this depth in front of the camera [m]
    outline_step: float = 0.004  # outline re-sampling step in normalised units (~5 px)

    def __post_init__(self) -> None:
        if self.margin_m < 0 or self.margin_px < 0:
            raise ConfigError(
                f"margins must be >= 0, got {self.margin_m} m and {self.margin_px} px"
            )
        if self.cylinder_sides < 6:
            raise ConfigError(f"cylinder_sides must be >= 6, got {self.cylinder_sides}")


def shape_vertices(kind: str, size: tuple[float, ...], margin_m: float, sides: int) -> np.ndarray:
    """(M, 3) vertices of a convex polyhedron containing a primitive grown by margin_m.

    Box: its 8 corners; cylinder (along z): a prism with `sides` faces circumscribing it;
    sphere: a polyhedron from 3 x 12 points circumscribing it.
    """
    if kind == "box":
        half = np.asarray(size, dtype=float) / 2.0 + margin_m
        corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])
        return corners * half
    if kind == "cylinder":
        r = (size[0] + margin_m) / np.cos(np.pi / sides)  # circumscribed polygon
        h = size[1] / 2.0 + margin_m
        a = 2.0 * np.pi * np.arange(sides) / sides
        ring = np.column_stack([r * np.cos(a), r * np.sin(a)])
        return np.vstack([np.column_stack([ring, np.full(sides, z)]) for z in (-h, h)])
    if kind == "sphere":
        r = size[0] + margin_m
        lat = np.radians([-60.0, 0.0, 60.0])
        lon = np.radians(np.arange(12) * 30.0)
        pts = [
            np.array([np.cos(b) * np.cos(a), np.cos(b) * np.sin(a), np.sin(b)])
            for b in lat
            for a in lon
        ]
        pts += [np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.0, -1.0])]
        return np.array(pts) * r * 1.25  # 1.25 > 1 / cos(half the largest angular gap)
    raise ConfigError(f"unknown shape kind {kind!r}; expected box, cylinder or sphere")


class ArmMasker:
    """Masks of the arm in any camera of the rig, from the joint state.

    Args:
        robot: a `pipevision.robot.RobotModel` (its collision shapes and kinematics).
        cfg: margins and resolution; defaults to `ArmMaskConfig()`.
        T_base_cam: (4, 4) left camera pose in the arm base frame (the system calibration);
            the robot model's own `T_base_cam` when None.
    """

    def __init__(
        self,
        robot: RobotLike,
        cfg: ArmMaskConfig | None = None,
        T_base_cam: np.ndarray | None = None,
    ) -> None:
        self.robot = robot
        self.cfg = cfg or ArmMaskConfig()
        T_base_cam = robot.T_base_cam if T_base_cam is None else T_base_cam
        self.T_base_cam = check_T(T_base_cam, "T_base_cam").copy()
        self._T_cam_vehicle = invert_T(robot.T_vehicle_base @ self.T_base_cam)
        c = self.cfg
        self._vertices = {
            id(s): shape_vertices(s.kind, s.size, c.margin_m, c.cylinder_sides)
            for s in robot.shapes()
        }

    def outlines(
        self,
        q_arm: np.ndarray,
        q_fingers: np.ndarray | float | None = None,
        T_cam_camx: np.ndarray | None = None,
        fov: CameraModel | None = None,
    ) -> list[np.ndarray]:
        """Per shape in view, its (K, 2) outline in undistorted normalised coordinates.

        Args:
            q_arm: (7,) arm joint angles [rad].
            q_fingers: finger angles [rad], as `RobotModel.fk`.
            T_cam_camx: (4, 4) pose of the camera in `cam` (identity: the left camera).
            fov: a camera whose field of view clips the outlines (recommended).
        """
        T_camx_cam = np.eye(4) if T_cam_camx is None else invert_T(T_cam_camx)
        T_camx_vehicle = T_camx_cam @ self._T_cam_vehicle
        box = fov_box(fov) if fov is not None else None
        outlines = []
        for shape, T_vehicle_shape in self.robot.shape_poses(q_arm, q_fingers):
            if shape.link.startswith("vehicle") and not self.cfg.include_vehicle:
                continue
            T = T_camx_vehicle @ T_vehicle_shape
            P = self._vertices[id(shape)] @ T[:3, :3].T + T[:3, 3]
            hull = convex_outline(P, self.cfg.z_near_m, box)
            if hull is not None:
                outlines.append(hull)
        return outlines

    def mask_from_outlines(
        self, outlines: list[np.ndarray], camera: CameraModel, scale: float = 1.0
    ) -> np.ndarray:
        """(H, W) bool mask of the outlines in the (distorted) image of `camera`.

        `scale` is the camera's resolution relative to full resolution (0.5 for a half-size
        image): it scales `margin_px`.
        """
        mask = fill_outlines(outlines, camera, self.cfg.outline_step)
        r = self.cfg.margin_px * scale
        if r >= 0.5 and outlines:
            k = int(2 * np.ceil(r) + 1)
            kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k))
            x, y, w, h = cv2.boundingRect(mask)  # dilate only around the arm
            x0, y0 = max(x - k, 0), max(y - k, 0)
            x1, y1 = min(x + w + k, camera.width), min(y + h + k, camera.height)
            if x1 > x0 and y1 > y0:
                mask[y0:y1, x0:x1] = cv2.dilate(mask[y0:y1, x0:x1], kernel)
        return mask > 0

    def mask(
        self,
        q_arm: np.ndarray,
        camera: CameraModel,
        T_cam_camx: np.ndarray | None = None,
        q_fingers: np.ndarray | float | None = None,
        scale: float = 1.0,
    ) -> np.ndarray:
        """(H, W) bool mask of the arm (with margins) in the image of `camera`.

        Args:
            q_arm: (7,) arm joint angles [rad].
            camera: the camera model of the image (any resolution).
            T_cam_camx: (4, 4) pose of that camera in `cam` (None: it is the left camera).
            q_fingers: finger angles [rad].
            scale: the camera's resolution relative to full resolution (scales margin_px).
        """
        outlines = self.outlines(q_arm, q_fingers, T_cam_camx, camera)
        return self.mask_from_outlines(outlines, camera, scale)
