"""A plain stereo pipe detector: the timing reference of the benchmarks (not the pipeline).

Written plainly with numpy and OpenCV, per image: grey-world gains, the yellow HSV band at half
resolution and its largest blob (the ROI), Canny edges at full resolution near the blob's
outline, the blob's axis (PCA) splitting them into the two limbs, and per limb a RANSAC line
refined by `cv2.fitLine` (Huber) on the undistorted normalised edge points: the tangent plane
through the camera centre. Per pair: each camera's bisector plane of its two tangent planes
(it holds the axis), and the axis as the two bisector planes' intersection. No arm mask, no
terminal or end, no pose filter, no tracking.

    .venv/bin/python tools/plain_detector.py   # detects the pipe on a few rendered pairs
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

HUE_MIN, HUE_MAX = 12, 48  # the yellow band on OpenCV's full hue scale (0-255)
SAT_MIN, VAL_MIN = 30, 30


@dataclass(frozen=True)
class PlainAxis:
    """The pipe axis in the left camera frame."""

    point: np.ndarray  # (3,) a point of the axis [m]
    direction: np.ndarray  # (3,) unit direction


def grey_world(bgr: np.ndarray) -> np.ndarray:
    """The image with each channel scaled to the mean of the three channel means."""
    means = bgr.reshape(-1, 3).mean(axis=0)
    gains = means.mean() / np.maximum(means, 1e-6)
    return cv2.convertScaleAbs(bgr * gains[None, None, :].astype(np.float32))


def roi_blob(bgr: np.ndarray) -> np.ndarray | None:
    """(H, W) uint8 mask of the largest yellow blob (found at half resolution), or None."""
    h, w = bgr.shape[:2]
    small = cv2.resize(bgr, (w // 2, h // 2), interpolation=cv2.INTER_AREA)
    hsv = cv2.cvtColor(small, cv2.COLOR_BGR2HSV_FULL)
    band = cv2.inRange(hsv, (HUE_MIN, SAT_MIN, VAL_MIN), (HUE_MAX, 255, 255))
    band = cv2.morphologyEx(band, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
    band = cv2.morphologyEx(band, cv2.MORPH_CLOSE, np.ones((5, 5), np.uint8))
    n, labels, stats, _ = cv2.connectedComponentsWithStats(band)
    if n < 2:
        return None
    best = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    if stats[best, cv2.CC_STAT_AREA] < 120:
        return None
    blob = (labels == best).astype(np.uint8) * 255
    return cv2.resize(blob, (w, h), interpolation=cv2.INTER_NEAREST)


def ransac_line(
    pts: np.ndarray, rng: np.random.Generator, tol: float, iters: int = 200
) -> np.ndarray | None:
    """(3,) line a x + b y + c = 0 (a^2 + b^2 = 1) through the inliers of (N, 2) points."""
    if len(pts) < 10:
        return None
    best: np.ndarray | None = None
    for _ in range(iters):
        i, j = rng.choice(len(pts), 2, replace=False)
        d = pts[j] - pts[i]
        n = np.array([-d[1], d[0]])
        norm = np.linalg.norm(n)
        if norm == 0:
            continue
        n /= norm
        inl = np.abs((pts - pts[i]) @ n) < tol
        if best is None or inl.sum() > best.sum():
            best = inl
    if best is None or best.sum() < 10:
        return None
    vx, vy, x0, y0 = cv2.fitLine(pts[best].astype(np.float32), cv2.DIST_HUBER, 0, 0.01, 0.01)
    a, b = float(-vy[0]), float(vx[0])
    return np.array([a, b, -(a * float(x0[0]) + b * float(y0[0]))])


def limb_planes(
    bgr: np.ndarray, K: np.ndarray, D: np.ndarray, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray] | None:
    """The two limbs' tangent planes (unit normals, the pipe on their positive side), or None.

    A plane through the camera centre with normal n holds the rays x with n . x = 0: in
    normalised coordinates it is the line n, fitted to the undistorted edge points.
    """
    img = grey_world(bgr)
    blob = roi_blob(img)
    if blob is None:
        return None
    grey = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
    x, y, w, h = cv2.boundingRect(blob)
    pad = 8
    x0, y0 = max(x - pad, 0), max(y - pad, 0)
    x1, y1 = min(x + w + pad, grey.shape[1]), min(y + h + pad, grey.shape[0])
    edges = cv2.Canny(cv2.GaussianBlur(grey[y0:y1, x0:x1], (5, 5), 1.2), 30, 90)
    near = blob[y0:y1, x0:x1]
    ring = cv2.subtract(
        cv2.dilate(near, np.ones((9, 9), np.uint8)), cv2.erode(near, np.ones((9, 9), np.uint8))
    )
    v, u = np.nonzero(cv2.bitwise_and(edges, ring))
    if len(u) < 40:
        return None
    uv = np.column_stack([u + x0, v + y0]).astype(np.float64)
    bv, bu = np.nonzero(blob[::4, ::4])
    body = np.column_stack([bu * 4, bv * 4]).astype(np.float64)
    c = body.mean(axis=0)
    _, vecs = np.linalg.eigh(np.cov((body - c).T))
    t, m = vecs[:, 1], vecs[:, 0]  # along the pipe, across it
    along = (uv - c) @ t
    lo, hi = np.percentile((body - c) @ t, [8, 92])
    keep = (along > lo) & (along < hi)  # away from the ends (the terminals)
    side = (uv - c) @ m
    xy = cv2.undistortPoints(uv.reshape(-1, 1, 2), K, D).reshape(-1, 2)
    xc = cv2.undistortPoints(c.reshape(1, 1, 2), K, D).reshape(2)
    tol = 1.5 / K[0, 0]
    planes = []
    for s in (side > 0, side < 0):
        line = ransac_line(xy[keep & s], rng, tol)
        if line is None:
            return None
        n = line / np.linalg.norm(line)
        planes.append(n if n @ [xc[0], xc[1], 1.0] > 0 else -n)
    return planes[0], planes[1]


def detect(left: np.ndarray, right: np.ndarray, rig: Any, seed: int = 0) -> PlainAxis | None:
    """The pipe axis (left camera frame) of a raw stereo pair, or None.

    `rig`: a stereo rig with `left`, `right` (K, D) and `T_right_left`.
    """
    rng = np.random.default_rng(seed)
    L, R = rig.left, rig.right
    pl = limb_planes(left, L.K, L.D, rng)
    pr = limb_planes(right, R.K, R.D, rng)
    if pl is None or pr is None:
        return None
    T_rl = np.asarray(rig.T_right_left, dtype=np.float64)
    R_rl, t_rl = T_rl[:3, :3], T_rl[:3, 3]
    b_l = pl[0] - pl[1]  # the axis is as far from both tangent planes: on this plane
    b_r = R_rl.T @ (pr[0] - pr[1])  # in the left frame, through the right centre
    o_r = -R_rl.T @ t_rl
    d = np.cross(b_l, b_r)
    if np.linalg.norm(d) < 1e-9:
        return None
    d /= np.linalg.norm(d)
    # the point of both planes nearest the left centre: b_l.p = 0, b_r.p = b_r.o_r, d.p = 0
    A = np.vstack([b_l, b_r, d])
    p = np.linalg.solve(A, np.array([0.0, b_r @ o_r, 0.0]))
    return PlainAxis(p, d)


def _check(n: int = 4) -> int:
    """Detects the pipe on rendered pairs; prints the angle and distance to the truth."""
    from pipevision.calib_files import load_stereo
    from pipevision.sim.render.files import DEFAULT_CALIB
    from pipevision.sim.render.renderer import Renderer
    from pipevision.sim.render.scenario import random_scene

    rig = load_stereo(DEFAULT_CALIB)
    renderer = Renderer(rig, "clear")
    rng = np.random.default_rng(3)
    bad = 0
    for i in range(n):
        scene = random_scene(rng, renderer.robot.T_vehicle_cam)
        pair = renderer.render(scene, i)
        axis = detect(pair.left, pair.right, rig)
        p = pair.truth.pipes[0]
        if axis is None:
            print(f"pair {i}: not found")
            bad += 1
            continue
        ang = np.degrees(np.arccos(min(1.0, abs(axis.direction @ p.axis_dir))))
        w = p.axis_point - axis.point
        dist = np.linalg.norm(w - (w @ axis.direction) * axis.direction)
        print(f"pair {i}: axis within {ang:.2f} deg and {dist * 100:.1f} cm of the truth")
        bad += int(ang > 5.0 or dist > 0.05)  # a rough check: a reference for timing
    return 1 if bad else 0


if __name__ == "__main__":
    raise SystemExit(_check())
