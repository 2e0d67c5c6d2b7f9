"""Arm mask reprojection: where the arm is in each image, from its joint state.

MARIS projected boxes around the arm links with each camera's P and filled their convex hulls.
Here every collision primitive of the URDF (box, cylinder, sphere; already 5 mm larger than the
visual solids) is inflated by a safety margin, replaced by a circumscribing convex polyhedron,
clipped by the plane z = z_near in front of the camera (a link reaching behind the camera would
otherwise project to nonsense), projected to normalised coordinates, where a convex solid's
image is the convex hull of its vertices' images, clipped to the field of view, densely
re-sampled along its outline, lens-distorted and filled. The mask is then dilated by a margin
in pixels. The same polygons serve any resolution (`CameraModel.scaled`).

Tracking needs the mask only in the band box: `box_mask` computes it there alone, from the
link vertices placed once per joint state (`placed`, shared by both cameras): links whose
projection misses the box are left out before any outline is traced, the others are filled
and dilated in the box grown by the dilation radius only.
Every true arm pixel (the full-resolution fill of the grown solids) is inside it, with the
`margin_px` dilation to spare. With `coarse_px` > 0, tracking's masks below full resolution are
dilated by that many more of their pixels (`conservative`): 1 makes them cover, in the box,
even the full-resolution mask WITH its `margin_px` (the coarser grid's rasterising loses up to
a pixel along the outline), at the cost of terminals next to the arm (0, the default: the box
mask is the detection's mask there).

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
    coarse_px: float = 0.0  # tracking's masks below full resolution: this many more pixels

    def __post_init__(self) -> None:
        if self.margin_m < 0 or self.margin_px < 0 or self.coarse_px < 0:
            raise ConfigError(
                f"margins must be >= 0, got {self.margin_m} m, {self.margin_px} px and "
                f"coarse_px {self.coarse_px}"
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
        self._stack: tuple[tuple[int, ...], np.ndarray, np.ndarray, np.ndarray] | None = None
        self._cameras: dict[CameraModel, tuple[tuple[float, float, float, float], np.ndarray]] = {}

    def placed(
        self, q_arm: np.ndarray, q_fingers: np.ndarray | float | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Every masked shape's polyhedron vertices in the vehicle frame, for one joint state.

        Returns:
            ((N, 3) stacked vertices [m], (S,) index of each shape's first vertex).
        """
        poses = [
            (shape, T)
            for shape, T in self.robot.shape_poses(q_arm, q_fingers)
            if self.cfg.include_vehicle or not shape.link.startswith("vehicle")
        ]
        if not poses:
            return np.zeros((0, 3)), np.zeros(0, np.int64)
        ids = tuple(id(shape) for shape, _ in poses)
        if self._stack is None or self._stack[0] != ids:  # the shapes' vertices, stacked once
            V = [self._vertices[i] for i in ids]
            sizes = np.array([len(v) for v in V])
            self._stack = (ids, np.vstack(V), np.repeat(np.arange(len(V)), sizes),
                           np.cumsum(sizes) - sizes)  # fmt: skip
        _, V_all, owner, starts = self._stack
        T_all = np.stack([T for _, T in poses])[owner]  # (N, 4, 4): each vertex's shape pose
        P = np.einsum("nij,nj->ni", T_all[:, :3, :3], V_all) + T_all[:, :3, 3]
        return P, starts

    def _in_camera(
        self, placed: tuple[np.ndarray, np.ndarray], T_cam_camx: np.ndarray | None
    ) -> list[np.ndarray]:
        """Each shape's vertices in the camera `T_cam_camx` (None: the left camera)."""
        return np.split(self._stacked_in_camera(placed, T_cam_camx), placed[1][1:])

    def _stacked_in_camera(
        self, placed: tuple[np.ndarray, np.ndarray], T_cam_camx: np.ndarray | None
    ) -> np.ndarray:
        """(N, 3) the stacked vertices in the camera `T_cam_camx` (None: the left camera)."""
        T_camx_cam = np.eye(4) if T_cam_camx is None else invert_T(T_cam_camx)
        T = T_camx_cam @ self._T_cam_vehicle
        return placed[0] @ T[:3, :3].T + T[:3, 3]

    def _camera(self, camera: CameraModel) -> tuple[tuple[float, float, float, float], np.ndarray]:
        """The camera's field of view (`fov_box`) and pixel rays, kept (no cache eviction)."""
        got = self._cameras.get(camera)
        if got is None:
            got = self._cameras[camera] = (fov_box(camera), camera.pixel_rays())
        return got

    def outlines(
        self,
        q_arm: np.ndarray,
        q_fingers: np.ndarray | float | None = None,
        T_cam_camx: np.ndarray | None = None,
        fov: CameraModel | None = None,
        placed: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> list[np.ndarray]:
        """Per shape in view, its (K, 2) outline in undistorted normalised coordinates.

        Args:
            q_arm: (7,) arm joint angles [rad].
            q_fingers: finger angles [rad], as `RobotModel.fk`.
            T_cam_camx: (4, 4) pose of the camera in `cam` (identity: the left camera).
            fov: a camera whose field of view clips the outlines (recommended).
            placed: `placed(q_arm, q_fingers)` when already computed.
        """
        placed = self.placed(q_arm, q_fingers) if placed is None else placed
        P = self._stacked_in_camera(placed, T_cam_camx)
        return self._hulls(P, placed[1], None if fov is None else self._camera(fov)[0])

    def _hulls(
        self,
        P: np.ndarray,
        starts: np.ndarray,
        fov: tuple[float, float, float, float] | None,
        near: tuple[float, float, float, float] | None = None,
    ) -> list[np.ndarray]:
        """`convex_outline` of each shape (vertices P[starts[i]:starts[i+1]]) that has one.

        All in one pass where that gives the same: a shape wholly behind z_near has none; one
        wholly in front is the hull of its vertices' images, clipped only when its bounds
        leave the view, and left out when they miss `near` (normalised bounds) or the view.
        """
        if not len(P):
            return []
        zn = self.cfg.z_near_m
        z = P[:, 2]
        front = np.minimum.reduceat(z, starts) >= zn
        seen = np.maximum.reduceat(z, starts) >= zn
        with np.errstate(divide="ignore", invalid="ignore"):
            xy = P[:, :2] / np.where(z > 0, z, np.nan)[:, None]
        lo, hi = np.minimum.reduceat(xy, starts), np.maximum.reduceat(xy, starts)
        keep = seen & ~front
        inside = np.ones(len(starts), bool)
        if fov is not None:
            keep |= front & _overlap_mask(lo, hi, fov)
            inside = (lo[:, 0] >= fov[0]) & (lo[:, 1] >= fov[1])
            inside &= (hi[:, 0] <= fov[2]) & (hi[:, 1] <= fov[3])
        else:
            keep |= front
        if near is not None:
            keep &= ~front | _overlap_mask(lo, hi, near)
        ends = np.append(starts[1:], len(P))
        out = []
        for i in np.flatnonzero(keep):
            s, e = starts[i], ends[i]
            if front[i] and inside[i]:  # convex_outline's own steps, without the copies
                hull = cv2.convexHull(xy[s:e].astype(np.float32)).reshape(-1, 2).astype(float)
                if len(hull) >= 3:
                    out.append(hull)
                continue
            got = convex_outline(P[s:e], zn, fov)
            if got is not None:
                out.append(got)
        return out

    def kernel(self, scale: float, conservative: bool = False) -> np.ndarray | None:
        """The mask's dilation kernel in an image `scale` times full resolution (None: none).

        An ellipse of radius `margin_px * scale` (rounded up); `conservative`, below full
        resolution: with every offset within `coarse_px` more (a disc), which covers the
        full-resolution mask.
        """
        r = self.cfg.margin_px * scale
        k = int(2 * np.ceil(r) + 1) if r >= 0.5 else 1
        base = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k)) if k > 1 else np.ones((1, 1))
        if conservative and scale < 1.0 and self.cfg.coarse_px > 0:
            R = r + self.cfg.coarse_px
            n = max(int(np.floor(R)), k // 2)
            yy, xx = np.mgrid[-n : n + 1, -n : n + 1]
            disc = (xx * xx + yy * yy <= R * R).astype(np.uint8)
            p = n - k // 2
            disc[p : p + k, p : p + k] |= base.astype(np.uint8)
            base = disc
        return None if base.shape == (1, 1) else base.astype(np.uint8)

    def mask_from_outlines(
        self,
        outlines: list[np.ndarray],
        camera: CameraModel,
        scale: float = 1.0,
        conservative: bool = False,
    ) -> np.ndarray:
        """(H, W) bool mask of the outlines in the (distorted) image of `camera`.

        `scale` is the camera's resolution relative to full resolution (0.5 for a half-size
        image): it scales `margin_px`; `conservative`: see `kernel`.
        """
        mask = fill_outlines(outlines, camera, self.cfg.outline_step)
        kernel = self.kernel(scale, conservative)
        if kernel is not None and outlines:
            k = kernel.shape[0]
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
            scale: the camera's resolution relative to full resolution (`kernel`).
        """
        outlines = self.outlines(q_arm, q_fingers, T_cam_camx, camera)
        return self.mask_from_outlines(outlines, camera, scale)

    def box_mask(
        self,
        placed: tuple[np.ndarray, np.ndarray],
        camera: CameraModel,
        box: tuple[int, int, int, int],
        T_cam_camx: np.ndarray | None = None,
        scale: float = 1.0,
    ) -> np.ndarray:
        """(y1 - y0, x1 - x0) bool: the conservative mask of `camera` in box (x0, y0, x1, y1).

        The whole image's mask (`mask_from_outlines(..., conservative=True)`) there, pixel for
        pixel (the same outlines, filled at whole-pixel offsets), computed there alone.

        Args:
            placed: the joint state's vertices (`placed`).
            camera: the camera model of the image (any resolution).
            box: pixels of that image (x1, y1 exclusive).
            T_cam_camx: (4, 4) pose of that camera in `cam` (None: it is the left camera).
            scale: the camera's resolution relative to full resolution (`kernel`).
        """
        x0, y0, x1, y1 = box
        kernel = self.kernel(scale, conservative=True)
        k = 0 if kernel is None else kernel.shape[0]
        pad = k // 2 + 1  # what the dilation brings into the box
        X0, Y0 = max(x0 - pad, 0), max(y0 - pad, 0)
        X1, Y1 = min(x1 + pad, camera.width), min(y1 + pad, camera.height)
        if X1 <= X0 or Y1 <= Y0:
            return np.zeros((max(y1 - y0, 0), max(x1 - x0, 0)), bool)
        fov, rays = self._camera(camera)
        nb = _normalised_bounds(camera, (X0, Y0, X1, Y1), rays)
        P = self._stacked_in_camera(placed, T_cam_camx)
        outlines = self._hulls(P, placed[1], fov, nb)  # whole, as the whole image's
        if not outlines:
            return np.zeros((y1 - y0, x1 - x0), bool)
        mask = fill_outlines(outlines, camera, self.cfg.outline_step, (X0, Y0, X1, Y1))
        if kernel is not None:
            mask = cv2.dilate(mask, kernel)
        return mask[y0 - Y0 : y1 - Y0, x0 - X0 : x1 - X0] > 0


def _overlap_mask(
    lo: np.ndarray, hi: np.ndarray, box: tuple[float, float, float, float]
) -> np.ndarray:
    """(S,) bool: the bounds lo, hi (S, 2) overlap the box (x0, y0, x1, y1)."""
    return (hi[:, 0] >= box[0]) & (hi[:, 1] >= box[1]) & (lo[:, 0] <= box[2]) & (lo[:, 1] <= box[3])


def _normalised_bounds(
    camera: CameraModel, region: tuple[int, int, int, int], rays: np.ndarray
) -> tuple[float, float, float, float]:
    """Normalised-coordinate bounds (x0, y0, x1, y1) of the distorted pixels of `region`.

    From the rays (`CameraModel.pixel_rays`) of the pixels along its outline, grown by 2 % of
    the size and 2 pixels (more than the half pixel from a centre to the pixel's edge):
    whatever the lens maps into the region is inside.
    """
    x0, y0, x1, y1 = region
    # each side's ends, middle and crossing of the principal row or column (a radial lens's
    # extremes along a side are at its ends or there; the pad covers the rest)
    cu, cv = (
        min(max(int(round(camera.cx)), x0), x1 - 1),
        min(max(int(round(camera.cy)), y0), y1 - 1),
    )
    mu, mv = (x0 + x1 - 1) // 2, (y0 + y1 - 1) // 2
    us = [x0, mu, cu, x1 - 1]
    vs = [y0, mv, cv, y1 - 1]
    cols = np.array(us + us + [x0] * 4 + [x1 - 1] * 4)
    rows = np.array([y0] * 4 + [y1 - 1] * 4 + vs + vs)
    border = rays[rows, cols, :2]
    xy = border[np.isfinite(border).all(axis=1)]
    if len(xy) == 0:
        return fov_box(camera)
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    pad = 0.02 * (hi - lo) + 2.0 / np.array([camera.fx, camera.fy])
    return (lo[0] - pad[0], lo[1] - pad[1], hi[0] + pad[0], hi[1] + pad[1])
