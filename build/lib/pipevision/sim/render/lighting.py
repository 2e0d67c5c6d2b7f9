"""Light sources of a condition in `world`, and the cast shadows of pipes, boards and the arm."""

from __future__ import annotations

import functools
from typing import Any

import cv2
import numpy as np

from pipevision.sim.render.conditions import WaterCondition
from pipevision.sim.render.meshes import cast_rays
from pipevision.sim.render.shading import floor_points_in_rects
from pipevision.sim.render.truth import LABEL_FLOOR, LABEL_VEHICLE, LABEL_WATER

_F32 = np.float32


def light_arrays(
    cond: WaterCondition, T_world_vehicle: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The `light` (5,) and `lamps` (L, 8) arrays of `shading.shade` for a vehicle pose."""
    sun = np.asarray(cond.sun_dir_world, float)
    light = np.array([cond.ambient, cond.sun, *(sun / np.linalg.norm(sun))])
    R, p = T_world_vehicle[:3, :3], T_world_vehicle[:3, 3]
    lamps = np.zeros((len(cond.lamps), 8))
    for i, lamp in enumerate(cond.lamps):
        axis = R @ np.asarray(lamp.direction_vehicle, float)
        lamps[i, :3] = R @ np.asarray(lamp.position_vehicle, float) + p
        lamps[i, 3:6] = axis / np.linalg.norm(axis)
        lamps[i, 6] = lamp.intensity
        lamps[i, 7] = np.radians(lamp.beam_half_angle_deg)
    return light, lamps


def _footprints(
    casters: list[np.ndarray],
    z_floor: float,
    travel: np.ndarray | None,
    lamp: np.ndarray | None,
    seen: np.ndarray,
) -> np.ndarray | None:
    """(R, 4) world (x0, x1, y0, y1) rectangles holding each caster and its shadow on the floor.

    Only casters inside the light's volume over the seen floor rectangle `seen` (x0, x1, y0, y1)
    can shade it; the others are skipped. None when a caster that can straddles a lamp's height
    (its shadow is unbounded): then the whole floor is tested.
    """
    planes = _light_volume(seen, z_floor, travel, lamp)
    rects = []
    for V in casters:
        if any(np.all(V @ n + dd < 0.0) for n, dd in planes):
            continue  # outside the volume the seen floor's light passes through
        if lamp is None:
            assert travel is not None
            s = V + travel * ((z_floor - V[:, 2]) / travel[2])[:, None]
        else:
            dz = V[:, 2] - lamp[2]
            if np.all(dz <= 0.0):
                continue  # wholly above the lamp (NED z up is -): it cannot shade the floor
            if np.any(dz <= 1e-3):
                return None
            s = lamp + (V - lamp) * ((z_floor - lamp[2]) / dz)[:, None]
        pts = np.concatenate([V[:, :2], s[:, :2]])
        lo, hi = pts.min(axis=0) - 0.02, pts.max(axis=0) + 0.02
        rects.append([lo[0], hi[0], lo[1], hi[1]])
    return np.asarray(rects, float).reshape(-1, 4)


def _light_volume(
    seen: np.ndarray, z_floor: float, travel: np.ndarray | None, lamp: np.ndarray | None
) -> list[tuple[np.ndarray, float]]:
    """Side planes (n, d), inside n . x + d >= 0, of the light reaching a floor rectangle.

    A pyramid from the lamp to the rectangle, or a prism along the sun's direction.
    """
    x0, x1, y0, y1 = seen
    C = np.array([[x0, y0, z_floor], [x1, y0, z_floor], [x1, y1, z_floor], [x0, y1, z_floor]])
    centre = C.mean(axis=0)
    planes = []
    for i in range(4):
        a, b = C[i], C[(i + 1) % 4]
        if lamp is None:
            assert travel is not None
            n = np.cross(b - a, travel)
        else:
            n = np.cross(a - lamp, b - lamp)
        if np.linalg.norm(n) < 1e-12:
            continue
        d = -float(n @ a)
        if n @ centre + d < 0:
            n, d = -n, -d
        planes.append((n, d))
    return planes


def shadow_mask(
    o: np.ndarray,
    d: np.ndarray,
    t: np.ndarray,
    label: np.ndarray,
    normal: np.ndarray,
    rc: Any,
    geometry_labels: np.ndarray,
    geometry_vertices: list[np.ndarray],
    light: np.ndarray,
    lamps: np.ndarray,
    z_floor: float,
    image_shape: tuple[int, int] | None = None,
) -> np.ndarray:
    """(1 + L, N) float32: 1 where the sun (row 0) or lamp l reaches the hit point of each ray.

    Shadow rays are cast only from object points and from floor points inside the footprint of
    some caster's shadow; the vehicle hull casts none (it would darken the floor below the
    vehicle, outside the cameras' view, and its huge footprint would cost many rays).
    When the rays are the pixels of an image (`image_shape` = (H, W)), floor points are tested
    on every second row and column and the result interpolated and blurred by 1 px: a soft
    penumbra, as the diffuse underwater light gives, for a quarter of the rays.
    """
    n = len(t)
    lit = np.ones((1 + len(lamps), n), _F32)
    casters = [
        V for V, lab in zip(geometry_vertices, geometry_labels, strict=True) if lab != LABEL_VEHICLE
    ]
    if not casters:
        return lit
    objects = (label != LABEL_FLOOR) & (label != LABEL_WATER)
    sources: list[tuple[int, np.ndarray | None]] = []
    if light[1] > 0:
        sources.append((0, None))
    sources += [(1 + i, lamps[i, :3]) for i in range(len(lamps))]
    seen = _seen_floor(o, d, label, t, z_floor, image_shape)
    for row, lamp in sources:
        travel = light[2:5] if lamp is None else None
        rects = _footprints(casters, z_floor, travel, lamp, seen)
        tested = np.arange(n) if image_shape is None else _every_second(image_shape)
        if rects is None:
            floor_cand = np.zeros(n, bool)
            floor_cand[tested] = label[tested] == LABEL_FLOOR
        else:
            floor_cand = floor_points_in_rects(o, d, t, label, rects, tested)
        idx = np.flatnonzero(objects | floor_cand)
        if not len(idx):
            continue
        P = o + t[idx, None] * d[idx]
        rays = np.empty((len(idx), 6), _F32)
        rays[:, :3] = P + 2e-3 * normal[idx]
        rays[:, 3:] = -light[2:5] if lamp is None else lamp - P
        th, gid, _ = cast_rays(rc, rays)
        blocker = geometry_labels[np.minimum(gid, len(geometry_labels) - 1)]
        limit = np.inf if lamp is None else 1.0
        blocked = np.isfinite(th) & (th < limit) & (blocker != LABEL_VEHICLE)
        lit[row, idx[blocked]] = 0.0
        if image_shape is not None and np.any(blocked & floor_cand[idx]):
            lit[row] = _interpolate_floor(lit[row], label == LABEL_FLOOR, image_shape)
    return lit


def _seen_floor(
    o: np.ndarray,
    d: np.ndarray,
    label: np.ndarray,
    t: np.ndarray,
    z_floor: float,
    shape: tuple[int, int] | None,
) -> np.ndarray:
    """World (x0, x1, y0, y1) bounding the floor points the rays see (+2 cm).

    For an image whose border rays all meet the floor plane, their crossings bound the seen
    floor (the frustum cuts the plane in the border's image); otherwise every floor hit counts.
    """
    if shape is not None:
        b = _border(shape)
        if np.all(d[b, 2] > 1e-6):
            xy = o[:2] + ((z_floor - o[2]) / d[b, 2])[:, None] * d[b, :2]
            lo, hi = xy.min(axis=0) - 0.02, xy.max(axis=0) + 0.02
            return np.array([lo[0], hi[0], lo[1], hi[1]])
    idx = np.flatnonzero(label == LABEL_FLOOR)
    if not len(idx):
        return np.array([0.0, 0.0, 0.0, 0.0])
    xy = o[:2] + t[idx, None] * d[idx, :2]
    lo, hi = xy.min(axis=0) - 0.02, xy.max(axis=0) + 0.02
    return np.array([lo[0], hi[0], lo[1], hi[1]])


@functools.lru_cache(maxsize=8)
def _border(shape: tuple[int, int]) -> np.ndarray:
    """Flat indices of the border pixels of an (H, W) image."""
    h, w = shape
    grid = np.arange(h * w).reshape(h, w)
    return np.unique(np.concatenate([grid[0], grid[-1], grid[:, 0], grid[:, -1]]))


@functools.lru_cache(maxsize=8)
def _every_second(shape: tuple[int, int]) -> np.ndarray:
    """Flat indices of the pixels on even rows and even columns of an (H, W) image."""
    h, w = shape
    return (np.arange(0, h, 2)[:, None] * w + np.arange(0, w, 2)[None, :]).ravel()


def _interpolate_floor(lit: np.ndarray, floor: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """Fill the floor pixels of `lit` from its values on the every-second-pixel grid.

    Interpolation is normalised by the floor mask, so objects' values do not leak onto it.
    """
    h, w = shape
    f = floor.reshape(h, w)[::2, ::2].astype(np.float32)
    v = lit.reshape(h, w)[::2, ::2] * f

    def up(a: np.ndarray) -> np.ndarray:
        a = cv2.resize(a, (w, h), interpolation=cv2.INTER_LINEAR)
        return cv2.GaussianBlur(a, (0, 0), 1.0)

    num, den = up(v), up(f)
    filled = np.where(den > 1e-3, num / np.maximum(den, 1e-3), 1.0).ravel()
    return np.where(floor, filled, lit).astype(np.float32)
