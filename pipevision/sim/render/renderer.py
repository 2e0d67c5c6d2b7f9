"""Synthetic underwater stereo renderer: open3d ray casting, water optics, sensor noise.

Per pixel, a ray through the exact (distorted) camera model is cast against the scene's triangle
meshes (pipes, boards, the arm and gripper, the vehicle) with open3d's RaycastingScene, only where
some mesh's image can be (its bounding rectangle); the floor is the analytic plane z = depth,
which is what a two-triangle floor mesh gives, at no cost. Pixels on a silhouette are
super-sampled with 2x2 rays; textures are box-filtered over the pixel footprint. Shading, light
and water are in `shading`, shadows in `lighting`, the camera's optics and noise in `imaging`.
With a `housing` (flat ports), each pixel's ray is the exact water ray of its lens behind its
port (Snell at both surfaces, `pipevision.housing`), from the port's outer surface (`port_rays`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np
import open3d as o3d

from pipevision.camera import CameraModel
from pipevision.errors import ArgumentError
from pipevision.housing import RefractiveCamera, RefractiveRig
from pipevision.projection import convex_outline, fill_outlines, fov_box
from pipevision.robot_protocol import RobotLike
from pipevision.sim.render.imaging import expose, scatter_blur
from pipevision.sim.render.lighting import light_arrays, shadow_mask
from pipevision.sim.render.meshes import (
    board_mesh,
    cast_rays,
    clutter_mesh,
    mesh_vertices,
    pipe_mesh,
    shape_mesh,
)
from pipevision.sim.render.port_rays import air_points, check_lenses, floor_hits_from, from_centre
from pipevision.sim.render.scene import Scene
from pipevision.sim.render.shading import floor_hits, shade, smooth_pipe_normals
from pipevision.sim.render.textures import board_params, floor_params, pipe_params
from pipevision.sim.render.truth import (
    LABEL_ARM,
    LABEL_BOARD,
    LABEL_CLUTTER,
    LABEL_GRIPPER,
    LABEL_PIPE,
    LABEL_VEHICLE,
    LABEL_WATER,
    CameraTruth,
    Truth,
    make_truth,
)
from pipevision.sim.render.water import WaterCondition, water_condition
from pipevision.stereo import StereoRig
from pipevision.transforms import invert_T

_F32 = np.float32
_Hits = tuple[np.ndarray, np.ndarray, np.ndarray]  # per ray: t, label, normal
_ROBOT_RGB = {LABEL_ARM: (0.42, 0.43, 0.45), LABEL_GRIPPER: (0.18, 0.18, 0.19)}
_ROBOT_RGB[LABEL_VEHICLE] = (0.30, 0.30, 0.28)


@dataclass(frozen=True)
class RenderedPair:
    """One rendered stereo pair: BGR uint8 images and the ground truth behind them."""

    left: np.ndarray  # (H, W, 3) uint8 BGR, left camera
    right: np.ndarray  # (H, W, 3) uint8 BGR, right camera
    truth: Truth  # poses, masks and depth
    rig: StereoRig  # the camera models at the output resolution (binned when binning=2)


@dataclass
class _Objects:
    """A scene made ready to cast: meshes in one RaycastingScene and per-ray shading inputs."""

    rc: Any  # o3d.t.geometry.RaycastingScene
    labels: np.ndarray  # (G,) label per geometry id
    vertices: list[np.ndarray]  # (N, 3) world vertices per geometry id
    T_world_boards: list[np.ndarray]
    albedo: np.ndarray = field(default_factory=lambda: np.zeros((256, 3)))  # RGB per label
    floor: np.ndarray = field(default_factory=lambda: np.zeros(16))  # floor texture parameters
    boards: np.ndarray = field(default_factory=lambda: np.zeros((0, 15)))  # board parameters
    pipes: np.ndarray = field(default_factory=lambda: np.zeros((0, 16)))  # pipe materials


class _CameraCache:
    """Per-camera constants: rays for every pixel centre, FOV bounds, exposure x vignetting."""

    def __init__(
        self, cam: CameraModel, cond: WaterCondition, housing: RefractiveCamera | None = None
    ) -> None:
        self.cam = cam
        self.housing = housing  # the lens' flat port, or None
        rays = np.asarray(cam.pixel_rays(), dtype=np.float64).reshape(-1, 3)
        self.rays = rays.astype(_F32)  # (N, 3) (x, y, 1) in the camera frame
        self.ray_norm = np.linalg.norm(rays, axis=1).astype(_F32)
        self.xy_min = rays[:, :2].min(axis=0) - 0.02
        self.xy_max = rays[:, :2].max(axis=0) + 0.02
        cos4 = 1.0 / self.ray_norm.astype(float) ** 4  # cos^4 of the angle off the optical axis
        self.gain = (cond.exposure * cos4**cond.vignetting).astype(_F32).reshape(cam.height, -1)


class Renderer:
    """Renders stereo pairs of a `Scene` as seen by a stereo rig on the vehicle.

    Args:
        rig: the stereo rig (full-resolution camera models and their relative pose).
        condition: a name in `WATERS` or a `WaterCondition`.
        robot: the robot model giving T_vehicle_cam and the arm geometry (default: packaged URDF).
        binning: 1, or 2 for 2x2 binning (the output and `RenderedPair.rig` at half resolution).
        supersample: 2x2 rays on silhouette pixels (anti-aliased object edges).
        pipe_segments: facets around each pipe mesh (the silhouette error is ~ r (1 - cos(pi/n))).
        housing: flat ports before the lenses `rig` (`housing.lens_rig()`); None: pinholes.
    """

    def __init__(
        self,
        rig: StereoRig,
        condition: str | WaterCondition = "clear",
        *,
        robot: RobotLike | None = None,
        binning: int = 1,
        supersample: bool = True,
        pipe_segments: int = 128,
        housing: RefractiveRig | None = None,
    ) -> None:
        if binning not in (1, 2):
            raise ArgumentError(f"binning must be 1 or 2, got {binning}")
        check_lenses(rig, housing)
        if robot is None:
            from pipevision.robot import RobotModel

            robot = RobotModel.load()
        self.rig = rig
        self.condition = water_condition(condition)
        self.robot = robot
        self.binning = binning
        self.supersample = supersample
        self.pipe_segments = pipe_segments
        # A binned pixel is rendered as one ray of the half-resolution camera, its textures
        # filtered over the binned footprint, its silhouettes super-sampled as at full resolution.
        self.out_rig = rig.scaled(0.5) if binning == 2 else rig
        self.housing = housing
        out_h = None if housing is None else housing.scaled(0.5) if binning == 2 else housing
        ports = (None, None) if out_h is None else (out_h.left, out_h.right)
        self._caches = tuple(
            _CameraCache(cam, self.condition, h)
            for cam, h in zip((self.out_rig.left, self.out_rig.right), ports, strict=True)
        )
        c = self.condition
        self._water = np.array([*c.beta_D, *c.beta_B, *c.B_inf], float)

    def camera_poses(self, T_world_vehicle: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(T_world_cam, T_world_cam_right) for a vehicle pose."""
        T_world_cam = T_world_vehicle @ self.robot.T_vehicle_cam
        return T_world_cam, T_world_cam @ invert_T(self.rig.T_right_left)

    def render(self, scene: Scene, seed: int = 0) -> RenderedPair:
        """Render the scene; `seed` sets the sensor noise (the scene itself is deterministic)."""
        obj = self._build(scene)
        T_world_cam, T_world_right = self.camera_poses(scene.T_world_vehicle)
        seeds = np.random.SeedSequence(seed).spawn(2)
        views = [
            self._render_view(cache, T_wc, scene, obj, np.random.default_rng(ss))
            for cache, T_wc, ss in zip(
                self._caches, (T_world_cam, T_world_right), seeds, strict=True
            )
        ]
        (left, tl), (right, tr) = views
        truth = make_truth(
            scene, T_world_cam, T_world_right, obj.T_world_boards, tl, tr, self.condition.name
        )
        return RenderedPair(left, right, truth, self.out_rig)

    # -- scene --------------------------------------------------------------------------------

    def _build(self, scene: Scene) -> _Objects:
        obj = _Objects(o3d.t.geometry.RaycastingScene(), np.zeros(0, np.int16), [], [])
        labels: list[int] = []

        def add(mesh: Any, label: int) -> None:
            gid = obj.rc.add_triangles(mesh)
            assert gid == len(labels), "open3d geometry ids are expected to count from 0"
            labels.append(label)
            obj.vertices.append(mesh_vertices(mesh))

        for i, pipe in enumerate(scene.pipes):
            add(pipe_mesh(pipe, self.pipe_segments), LABEL_PIPE + i)
            obj.albedo[LABEL_PIPE + i] = pipe.rgb
        for i, item in enumerate(scene.clutter):
            add(clutter_mesh(item), LABEL_CLUTTER + i)
            obj.albedo[LABEL_CLUTTER + i] = item.rgb
        q_arm = np.zeros(7) if scene.q_arm is None else np.asarray(scene.q_arm, float)
        if scene.q_arm is not None or scene.draw_vehicle:
            for shape, T_vehicle_shape in self.robot.visual_poses(q_arm, scene.q_fingers):
                label = _shape_label(shape.link)
                if label == LABEL_VEHICLE and not scene.draw_vehicle:
                    continue
                if label != LABEL_VEHICLE and scene.q_arm is None:
                    continue
                add(
                    shape_mesh(shape.kind, shape.size, scene.T_world_vehicle @ T_vehicle_shape),
                    label,
                )
        for label, rgb in _ROBOT_RGB.items():
            obj.albedo[label] = rgb
        link_poses = self.robot.fk(q_arm) if scene.boards else {}
        boards = []
        for i, board in enumerate(scene.boards):
            T_world_board = board.T_link_board
            if board.link is not None:
                T_world_board = scene.T_world_vehicle @ link_poses[board.link] @ board.T_link_board
            obj.T_world_boards.append(T_world_board)
            add(board_mesh(board, T_world_board), LABEL_BOARD + i)
            boards.append(board_params(board, invert_T(T_world_board)))
        obj.labels = np.asarray(labels, np.int16)
        obj.floor = floor_params(scene.floor)
        obj.pipes = pipe_params(scene.pipes)
        obj.boards = np.asarray(boards, float).reshape(-1, 15)
        return obj

    # -- one camera ---------------------------------------------------------------------------

    def _region(self, cache: _CameraCache, T_cam_world: np.ndarray, obj: _Objects) -> np.ndarray:
        """(H*W,) bool: pixels whose ray may hit a mesh (each mesh's image's convex hull).

        Meshes outside the view frustum are skipped; one straddling the camera's plane is cut
        there through its bounding box's corners (cheaper than all its vertices' pairs).
        """
        cam = cache.cam
        lo, hi = cache.xy_min, cache.xy_max
        box = fov_box(cam)
        outlines = []
        for V_world in obj.vertices:
            V = V_world @ T_cam_world[:3, :3].T + T_cam_world[:3, 3]
            z = V[:, 2]
            if (
                np.all(z <= 1e-3)
                or np.all(V[:, 0] < lo[0] * z)
                or np.all(V[:, 0] > hi[0] * z)
                or np.all(V[:, 1] < lo[1] * z)
                or np.all(V[:, 1] > hi[1] * z)
            ):
                continue  # outside the view frustum
            if np.any(z <= 1e-3):
                a, b = V.min(axis=0), V.max(axis=0)
                V = np.array(
                    [[x, y, w] for x in (a[0], b[0]) for y in (a[1], b[1]) for w in (a[2], b[2])]
                )
            if cache.housing is not None:
                V = air_points(V, cache.housing)
            hull = convex_outline(V, 1e-3, box)
            if hull is not None:
                outlines.append(hull)
        mask = fill_outlines(outlines, cam, step=4.0 / cam.fx)
        # A margin for the outline's chords and the 2x2 sub-pixel rays.
        return cv2.dilate(mask, np.ones((7, 7), np.uint8)).ravel() > 0

    def _trace(
        self,
        T_world_cam: np.ndarray,
        rays_cam: np.ndarray,
        scene: Scene,
        obj: _Objects,
        cast: np.ndarray | None,
        origins_cam: np.ndarray | None = None,
    ) -> tuple[np.ndarray, _Hits, np.ndarray | None]:
        """World directions d of camera rays (N, 3), their nearest hits (t, label, normal), path.

        t is in units of |d|; normals are unit, in `world`. Rays are cast against the meshes
        where `cast` is True (all when None); the floor is hit analytically. Rays from
        `origins_cam` (N, 3) [m] (behind a port) come back as seen from the centre, with their
        water path (N,) [m] (`port_rays.from_centre`); else path is None.
        """
        o = T_world_cam[:3, 3]
        if origins_cam is None:
            d, t, label, normal = floor_hits(o, T_world_cam[:3, :3], rays_cam, scene.floor.depth_m)
        else:
            o, d, t, label, normal = floor_hits_from(T_world_cam, origins_cam, rays_cam, scene)
        idx = np.arange(len(d)) if cast is None else np.flatnonzero(cast)
        if len(obj.labels) and len(idx):
            rays = np.empty((len(idx), 6), _F32)
            rays[:, :3] = o if o.ndim == 1 else o[idx]
            rays[:, 3:] = d[idx]
            th, gid, nrm = cast_rays(obj.rc, rays)
            closer = th < t[idx]
            sel = idx[closer]
            t[sel] = th[closer]
            label[sel] = obj.labels[gid[closer]]
            normal[sel] = nrm[closer]
        smooth_pipe_normals(o, d, t, label, normal, scene)
        if origins_cam is not None:
            return from_centre(T_world_cam[:3, 3], o, d, (t, label, normal))
        return d, (t, label, normal), None

    def _shade(
        self,
        o: np.ndarray,
        d: np.ndarray,
        ray_norm: np.ndarray,
        hits: _Hits,
        scene: Scene,
        obj: _Objects,
        fx: float,
        image_shape: tuple[int, int] | None = None,
    ) -> np.ndarray:
        """(N, 3) float32 RGB radiance along each ray (the pixels of an image_shape image)."""
        t, label, normal = hits
        light, lamps = light_arrays(self.condition, scene.T_world_vehicle)
        lit = shadow_mask(
            o, d, t, label, normal, obj.rc, obj.labels, obj.vertices, light, lamps,
            scene.floor.depth_m, image_shape,
        )  # fmt: skip
        out = np.empty((len(d), 3), _F32)
        shade(
            np.asarray(o, float), d, ray_norm, t, label, normal, lit, obj.albedo, obj.floor,
            obj.boards, light, lamps, self._water, fx, out, obj.pipes,
        )  # fmt: skip
        return out

    def _render_view(
        self,
        cache: _CameraCache,
        T_world_cam: np.ndarray,
        scene: Scene,
        obj: _Objects,
        rng: np.random.Generator,
    ) -> tuple[np.ndarray, CameraTruth]:
        cam = cache.cam
        H, W = cam.height, cam.width
        o = T_world_cam[:3, 3]
        region = self._region(cache, invert_T(T_world_cam), obj)
        d, hits, ray_norm, fx = self._cast(cache, T_world_cam, scene, obj, region)
        rad = self._shade(o, d, ray_norm, hits, scene, obj, fx, (H, W))
        t, label, _ = hits
        label_img = label.reshape(H, W)
        if self.supersample:
            e = _silhouette_pixels(label_img)
            if len(e):
                rad[e] = self._supersample(e, cache, T_world_cam, scene, obj)
        hit = label != LABEL_WATER
        z = t if cache.housing is None else d.astype(float) @ T_world_cam[:3, 2]  # port: t = 1
        depth = np.where(hit, z, np.inf).reshape(H, W).astype(_F32)
        range_m = np.where(hit, t * ray_norm, np.inf).reshape(H, W)
        img = scatter_blur(rad.reshape(H, W, 3), range_m, self.condition, 1.0 / self.binning)
        bgr = expose(img, self.condition, rng, cache.gain, self.binning)
        return bgr, CameraTruth(T_world_cam, label_img, depth)

    def _supersample(
        self, e: np.ndarray, cache: _CameraCache, T_world_cam: np.ndarray, scene: Scene,
        obj: _Objects,
    ) -> np.ndarray:  # fmt: skip
        """(len(e), 3) radiance of pixels e averaged over a 2x2 grid of sub-pixel rays."""
        v, u = np.divmod(e, cache.cam.width)
        offs = np.array([[-0.25, -0.25], [0.25, -0.25], [-0.25, 0.25], [0.25, 0.25]])
        uv = (np.column_stack([u, v])[:, None, :] + offs[None]).reshape(-1, 2)
        d, hits, norm, fx = self._cast(cache, T_world_cam, scene, obj, None, uv)
        rad = self._shade(T_world_cam[:3, 3], d, norm, hits, scene, obj, fx)
        return rad.reshape(-1, 4, 3).mean(axis=1)

    def _cast(
        self, cache: _CameraCache, T_world_cam: np.ndarray, scene: Scene, obj: _Objects,
        cast: np.ndarray | None, uv: np.ndarray | None = None,
    ) -> tuple[np.ndarray, _Hits, np.ndarray, float]:  # fmt: skip
        """Trace every pixel's ray (or those of pixels uv): d, hits, ray_norm and fx [px].

        Behind a port, the hits are seen from the centre (t = 1) and ray_norm is the water path.
        """
        h = cache.housing
        if h is None:
            rays = cache.rays if uv is None else cache.cam.unproject(uv).astype(_F32)
            norm = cache.ray_norm if uv is None else np.linalg.norm(rays, axis=1)
            d, hits, _ = self._trace(T_world_cam, rays, scene, obj, cast)
            return d, hits, norm, cache.cam.fx
        o, w = h.pixel_rays() if uv is None else h.water_rays(uv)
        d, hits, path = self._trace(T_world_cam, w.astype(_F32), scene, obj, cast, o)
        assert path is not None
        return d, hits, path, cache.cam.fx * h.port.n_water  # the footprint narrows in water


def _shape_label(link: str) -> int:
    if link.startswith("vehicle"):
        return LABEL_VEHICLE
    if link.startswith("finger") or "palm" in link or "gripper" in link:
        return LABEL_GRIPPER
    return LABEL_ARM


def _silhouette_pixels(label_img: np.ndarray) -> np.ndarray:
    """Flat indices of pixels whose label differs from a 4-neighbour's."""
    edge = np.zeros(label_img.shape, bool)
    dh = label_img[:, 1:] != label_img[:, :-1]
    dv = label_img[1:, :] != label_img[:-1, :]
    edge[:, 1:] |= dh
    edge[:, :-1] |= dh
    edge[1:, :] |= dv
    edge[:-1, :] |= dv
    return np.flatnonzero(edge)
