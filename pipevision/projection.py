"""Images of convex solids: clip at the near plane, hull, clip to the view, distort, fill.

A convex solid's image in normalised coordinates (x/z, y/z) is the convex hull of its vertices'
images, once the solid is cut by a plane z = z_near in front of the camera (a solid reaching
behind the camera would otherwise project to nonsense). The hull is clipped to the field of
view, re-sampled densely along its outline, lens-distorted and filled. The arm mask and the
renderer's ray-casting regions both use this.
"""

from __future__ import annotations

from functools import lru_cache

import cv2
import numpy as np

from pipevision.camera import CameraModel


def clip_near(P_cam: np.ndarray, z_near: float) -> np.ndarray:
    """(K, 3) vertices of the convex hull of P_cam cut by the half-space z >= z_near."""
    front = P_cam[:, 2] >= z_near
    if front.all() or not front.any():
        return P_cam[front]
    F, B = P_cam[front], P_cam[~front]
    s = (F[:, None, 2] - z_near) / (F[:, None, 2] - B[None, :, 2])  # (nF, nB) in (0, 1]
    cut = F[:, None, :] + s[..., None] * (B[None, :, :] - F[:, None, :])
    return np.vstack([F, cut.reshape(-1, 3)])


@lru_cache(maxsize=16)
def fov_box(camera: CameraModel) -> tuple[float, float, float, float]:
    """Normalised-coordinate bounds (x0, y0, x1, y1) of the image, with a 10% margin."""
    w, h = camera.width, camera.height
    t = np.linspace(0.0, 1.0, 33)
    border = np.vstack(
        [
            np.column_stack([t * (w - 1), np.zeros_like(t)]),
            np.column_stack([t * (w - 1), np.full_like(t, h - 1)]),
            np.column_stack([np.zeros_like(t), t * (h - 1)]),
            np.column_stack([np.full_like(t, w - 1), t * (h - 1)]),
        ]
    )
    xy = camera.normalize(border)
    xy = xy[np.isfinite(xy).all(axis=1)]
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    pad = 0.1 * (hi - lo)
    return (lo[0] - pad[0], lo[1] - pad[1], hi[0] + pad[0], hi[1] + pad[1])


def clip_polygon_to_box(poly: np.ndarray, box: tuple[float, float, float, float]) -> np.ndarray:
    """(K, 2) convex polygon clipped to an axis-aligned box (Sutherland-Hodgman)."""
    x0, y0, x1, y1 = box
    out = np.asarray(poly, dtype=float)
    lo, hi = out.min(axis=0), out.max(axis=0)
    if lo[0] >= x0 and lo[1] >= y0 and hi[0] <= x1 and hi[1] <= y1:
        return out  # inside: nothing to clip
    if hi[0] < x0 or hi[1] < y0 or lo[0] > x1 or lo[1] > y1:
        return out[:0]  # outside
    for axis, bound, keep_above in ((0, x0, True), (0, x1, False), (1, y0, True), (1, y1, False)):
        if len(out) == 0:
            break
        s = out[:, axis] - bound if keep_above else bound - out[:, axis]
        nxt = np.roll(out, -1, axis=0)
        s_nxt = np.roll(s, -1)
        pts = []
        for p, q, sp, sq in zip(out, nxt, s, s_nxt, strict=True):
            if sp >= 0:
                pts.append(p)
            if (sp >= 0) != (sq >= 0):
                pts.append(p + (q - p) * (sp / (sp - sq)))
        out = np.array(pts).reshape(-1, 2)
    return out


def densify(poly: np.ndarray, step: float) -> np.ndarray:
    """(M, 2) points along a closed polygon's edges, at most `step` apart."""
    return densify_all([poly], step)[0]


def densify_all(polys: list[np.ndarray], step: float) -> list[np.ndarray]:
    """`densify` of every closed polygon, in one pass over all their edges."""
    sizes = np.array([len(p) for p in polys])
    P = np.concatenate(polys)
    first = np.repeat(np.cumsum(sizes) - sizes, sizes)  # each vertex's polygon's first vertex
    nxt = np.arange(len(P)) + 1
    nxt = np.where(nxt - first >= np.repeat(sizes, sizes), first, nxt)  # closes each polygon
    seg = P[nxt] - P
    n = np.maximum(np.ceil(np.linalg.norm(seg, axis=1) / step).astype(int), 1)
    edge = np.repeat(np.arange(len(P)), n)
    start = np.cumsum(n) - n
    frac = (np.arange(n.sum()) - np.repeat(start, n)) / np.repeat(n, n)
    out = P[edge] + seg[edge] * frac[:, None]
    per_poly = np.add.reduceat(n, np.cumsum(sizes) - sizes) if len(P) else n
    return np.split(out, np.cumsum(per_poly)[:-1])


def convex_outline(
    P_cam: np.ndarray, z_near: float, box: tuple[float, float, float, float] | None
) -> np.ndarray | None:
    """(K, 2) outline in normalised coordinates of the convex hull of P_cam, or None if unseen.

    Args:
        P_cam: (N, 3) vertices of a convex solid in the camera frame [m].
        z_near: the solid is cut at z = z_near [m] first.
        box: the field of view (`fov_box`) to clip the outline to, or None.
    """
    P = clip_near(P_cam, z_near)
    if len(P) < 3:
        return None
    xy = P[:, :2] / P[:, 2:3]
    hull = cv2.convexHull(xy.astype(np.float32)).reshape(-1, 2).astype(float)
    if box is not None:
        hull = clip_polygon_to_box(hull, box)
    return hull if len(hull) >= 3 else None


def fill_outlines(
    outlines: list[np.ndarray],
    camera: CameraModel,
    step: float,
    region: tuple[int, int, int, int] | None = None,
) -> np.ndarray:
    """(H, W) uint8 mask (255 inside) of normalised-coordinate outlines in `camera`'s image.

    Each outline is re-sampled every `step` (normalised units), distorted and filled on its own:
    convex before the distortion, only nearly so after, and fillPoly of several polygons at
    once would use the even-odd rule. `region` (x0, y0, x1, y1), x1 and y1 exclusive: only
    those pixels, as a (y1 - y0, x1 - x0) mask (the same pixels as the whole image's there:
    the fixed-point vertices are shifted by whole pixels).
    """
    x0, y0, x1, y1 = (0, 0, camera.width, camera.height) if region is None else region
    mask = np.zeros((y1 - y0, x1 - x0), np.uint8)
    if not outlines:
        return mask
    dense = densify_all(outlines, step)
    xy_d = camera.distort(np.concatenate(dense))  # one lens-model call for all outlines
    uv = np.column_stack([camera.fx * xy_d[:, 0] + camera.cx, camera.fy * xy_d[:, 1] + camera.cy])
    shift = np.array([x0 * 16, y0 * 16], np.int64)
    for part in np.split(uv, np.cumsum([len(d) for d in dense])[:-1]):
        part = part[np.isfinite(part).all(axis=1)]
        if len(part) >= 3:
            fixed = (np.round(part * 16.0).astype(np.int64) - shift).astype(np.int32)
            cv2.fillPoly(mask, [fixed], 255, cv2.LINE_8, shift=4)
    return mask
