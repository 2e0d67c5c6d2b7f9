"""Colour-free region of interest: what stands 2-30 cm above the floor, seen by both cameras.

The pipe's colour is the user's (yellow, grey PVC, black HDPE, faded, grown over); its shape is
not: a cylinder of the known radius lying on (or just above) a floor. This stage finds it by
stereo height, not by hue (docs/detection.md, "ROI modes"):

1. both raw images resized to a small rectified pair (`ShapeRoiConfig.width_px` wide, the
   rig's own rectification, `StereoRig.rectify`), converted to grey;
2. dense disparity by OpenCV's semi-global matcher (`cv2.StereoSGBM`), over the disparities of
   `min_range_m`..`max_range_m`;
3. the floor: the dominant plane of the valid 3D points, by RANSAC and a least-squares refit
   on its inliers (no floor plane, or too few of the points on it: no ROI);
4. the pixels `min_height_m`..`max_height_m` above that plane (towards the camera), opened,
   split into connected regions, kept when they are long and about a pipe across
   (`min_elongation`, `width_m`: their width in metres at their own depth);
5. each kept region made the rectangle along its principal axis, `inset` of its width across
   (the matcher spreads a near object's disparity onto its background by about half its
   block, raggedly), carried into each camera's raw ROI-resolution image: the left one
   through the rectification's inverse (a lookup built once), the right one moved by the
   disparity fitted along the axis first.

The edge stage then looks for the limbs around these regions as it does around a colour blob
(`detect2d`); its material test (`EdgeConfig.min_chroma`) is set to `edge_min_chroma` there,
since an achromatic pipe's edge changes the brightness only.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import cv2
import numpy as np

from pipevision.errors import ConfigError, check_count, check_non_negative
from pipevision.stereo import Rectification, StereoRig
from pipevision.vision.edges.band_search import PredictedLines

NOTHING_RAISED = "no shape ROI: nothing long stands above the floor"


@dataclass(frozen=True)
class ShapeRoiConfig:
    """Settings of the stereo-height ROI (lengths in metres, pixels of the disparity pair)."""

    width_px: int = 256  # width of the rectified pair the disparity is computed on [px]
    # ... and of a second, finer pair when the first finds no region (0: none): a pipe along
    # the baseline gives the matcher its limbs along the rows, and only a finer pair its height
    retry_width_px: int = 384
    # ... only when the first pass rejected a raised region of at least this many pixels (a
    # near-miss: a pipe fragment the finer pair may complete; a bare floor has none; 0: always,
    # every row) [px of the first pair]
    retry_min_area_px: int = 20
    # ... and matched only in the rows of those regions, this far beyond them [px of the retry]
    retry_margin_px: int = 24
    min_range_m: float = 0.7  # nearest point the disparity search covers [m]
    max_range_m: float = 5.0  # farthest point it covers (the floor beyond is not used) [m]
    block_px: int = 3  # matcher block size (odd) [px]
    matcher: str = "sgbm"  # "sgbm" (cv2.StereoSGBM, 3-way) or "bm" (cv2.StereoBM, faster)
    uniqueness: int = 10  # SGBM uniqueness ratio [%]
    plane_tol_m: float = 0.015  # a floor point lies this close to the plane [m]
    ransac_iters: int = 60  # RANSAC draws of the floor plane
    min_floor_fraction: float = 0.3  # the floor must hold this fraction of the valid points
    min_height_m: float = 0.03  # a pipe pixel stands at least this far above the floor [m]
    # ... and this many disparity errors [px] above it (the height's noise grows as Z^2)
    noise_px: float = 0.6
    max_height_m: float = 0.30  # ... and at most this far [m]
    min_elongation: float = 2.5  # length / width of a region (principal axes)
    width_m: tuple[float, float] = (0.04, 0.30)  # a region's width across its axis [m]
    min_area_px: int = 40  # smallest region, in pixels of the disparity pair
    inset: float = 0.8  # a region's ROI: this fraction of its width, along its axis
    max_regions: int = 3  # keep at most this many regions, largest first
    edge_min_chroma: float = 0.0  # the edge stage's `min_chroma` around a shape ROI
    edge_inner_px: float = 10.0  # ... and its `inner_px` (the rectangle's edge may lie outside)
    # ... and its `rim_onset`: a shaded achromatic pipe's limb is the darkening outside its ramp
    edge_rim: float = 0.25
    # a pipe whose ROI pixels are this saturated (median, 0-255) gets a hue band of its own,
    # the arc of `learn_keep` of their hues, within `learn_reach_px` of the ROI (0: never)
    learn_min_sat: int = 60
    learn_keep: float = 0.9
    learn_reach_px: int = 6

    def __post_init__(self) -> None:
        if self.width_px < 64:
            raise ConfigError(f"shape.width_px must be >= 64, got {self.width_px}")
        if not 0.0 < self.min_range_m < self.max_range_m:
            raise ConfigError(
                f"shape ranges must satisfy 0 < min_range_m < max_range_m, got "
                f"{self.min_range_m}, {self.max_range_m}"
            )
        if self.matcher not in ("sgbm", "bm"):
            raise ConfigError(f"shape.matcher must be 'sgbm' or 'bm', got {self.matcher!r}")
        if self.block_px < 1 or self.block_px % 2 == 0:
            raise ConfigError(f"shape.block_px must be odd and positive, got {self.block_px}")
        if self.retry_width_px and self.retry_width_px < 64:
            raise ConfigError(f"shape.retry_width_px must be 0 or >= 64, got {self.retry_width_px}")
        check_non_negative("shape.edge_rim", self.edge_rim, " (0: off)")
        check_count("shape.retry_min_area_px", self.retry_min_area_px)
        check_count("shape.retry_margin_px", self.retry_margin_px)
        if not 0.0 <= self.min_height_m < self.max_height_m:
            raise ConfigError(
                f"shape heights must satisfy 0 <= min_height_m < max_height_m, got "
                f"{self.min_height_m}, {self.max_height_m}"
            )


@dataclass(frozen=True)
class ShapeRoi:
    """The colour-free ROI of one pair: a band per camera at ROI resolution, or why none."""

    left: np.ndarray | None  # (h, w) uint8 0/255 in the left raw ROI-resolution image
    right: np.ndarray | None  # (h, w) uint8 0/255 in the right one
    reason: str | None  # None when a region was kept
    floor: np.ndarray | None  # (4,) plane (n, c) in `rect`, n . X + c = height [m]
    n_regions: int  # regions kept
    ms: float = 0.0  # wall time of the search [ms]


class ShapeRoiFinder:
    """Stereo-height ROI of a rig's pairs (the maps and the matcher are built once).

    Args:
        rig: the full-resolution rig.
        roi_scale: resolution of the ROI images the bands are returned at (as `Detect2DConfig`).
        cfg: settings.
    """

    def __init__(self, rig: StereoRig, roi_scale: float, cfg: ShapeRoiConfig | None = None):
        self.cfg = cfg or ShapeRoiConfig()
        self._rig, self._roi_scale, self._built = rig, roi_scale, False
        retry = self.cfg.retry_width_px
        self._retry = None
        if retry > self.cfg.width_px and retry < rig.left.width:
            finer = replace(self.cfg, width_px=retry, retry_width_px=0)
            self._retry = ShapeRoiFinder(rig, roi_scale, finer)

    def _build(self) -> None:
        """The rectification maps, the matcher and the maps back, on the first `find`.

        A pair the colour ROI finds never needs them, and they take ~0.5 s.
        """
        rig, roi_scale, cfg = self._rig, self._roi_scale, self.cfg
        self._built = True
        s = min(1.0, cfg.width_px / rig.left.width)
        self.scale = s
        small = rig.scaled(s)
        self.size = small.left.size
        rect = small.rectify(alpha=0.0)
        (self._lx, self._ly), (self._rx, self._ry) = rect.maps()
        self.f = float(rect.P1[0, 0])
        self.baseline = rect.baseline
        self.Q = np.array(rect.Q, np.float32)
        d_max = self.f * self.baseline / cfg.min_range_m
        d_min = max(0, int(np.floor(self.f * self.baseline / cfg.max_range_m)))
        n_disp = int(np.ceil((d_max - d_min) / 16.0)) * 16
        self.d_min = d_min
        self.pad = d_min + n_disp  # SGBM leaves this many left columns without a disparity
        b = cfg.block_px
        self.sgbm: cv2.StereoMatcher
        if cfg.matcher == "bm":
            bm = cv2.StereoBM.create(numDisparities=n_disp, blockSize=max(b, 5))
            bm.setMinDisparity(d_min)
            bm.setTextureThreshold(3)
            bm.setUniquenessRatio(cfg.uniqueness)
            bm.setSpeckleWindowSize(50)
            bm.setSpeckleRange(2)
            self.sgbm = bm
        else:
            self.sgbm = cv2.StereoSGBM.create(
                minDisparity=d_min, numDisparities=n_disp, blockSize=b, P1=8 * b * b,
                P2=32 * b * b, disp12MaxDiff=1, uniquenessRatio=cfg.uniqueness,
                speckleWindowSize=50, speckleRange=2, mode=cv2.STEREO_SGBM_MODE_SGBM_3WAY,
            )  # fmt: skip
        self._maps_back(rig, rect, roi_scale, s)

    def _maps_back(self, rig: StereoRig, rect: Rectification, roi_scale: float, s: float) -> None:
        """Where each raw ROI-resolution pixel falls in the rectified pair."""
        roi = rig.scaled(roi_scale)
        self.roi_size = roi.left.size
        w, h = self.roi_size
        u, v = np.meshgrid(np.arange(w, dtype=float), np.arange(h, dtype=float))
        uv = np.column_stack([u.ravel(), v.ravel()])
        uv_s = (uv + 0.5) * (s / roi_scale) - 0.5  # pixel-centre convention of `scaled`
        self._back = []
        for side in ("left", "right"):
            p = rect.rectify_points(uv_s, side).astype(np.float32)
            p = np.nan_to_num(p, nan=-1.0)
            self._back.append((p[:, 0].reshape(h, w).copy(), p[:, 1].reshape(h, w).copy()))

    def find(self, left_bgr: np.ndarray, right_bgr: np.ndarray) -> ShapeRoi:
        """The ROI bands of one raw (distorted) pair at full (or any) resolution."""
        t0 = time.perf_counter()
        if not self._built:
            self._build()
        res, near = self._find(left_bgr, right_bgr)
        if res.reason == NOTHING_RAISED and self._retry is not None and near is not None:
            # a floor, and on it a region too short or too thin to keep: the finer pair, in
            # that region's rows, on the same floor (the rectified frame is that of every scale)
            retry = self._retry
            if not retry._built:
                retry._build()
            k = retry.size[1] / self.size[1]
            m = retry.cfg.retry_margin_px
            rows = (max(0, int(near[0] * k) - m), min(retry.size[1], int(np.ceil(near[1] * k)) + m))
            res, _ = retry._find(left_bgr, right_bgr, rows, res.floor)
        return replace(res, ms=(time.perf_counter() - t0) * 1e3)

    def _find(
        self,
        left_bgr: np.ndarray,
        right_bgr: np.ndarray,
        rows: tuple[int, int] | None = None,
        floor: np.ndarray | None = None,
    ) -> tuple[ShapeRoi, tuple[int, int] | None]:
        """The ROI of the pair, and the rows its near-misses span (`_regions`).

        The retry passes `rows` (first, end) to match only those, and the coarse pair's `floor`.
        """
        cfg = self.cfg
        y0, y1 = rows or (0, self.size[1])
        gl = self._grey_rect(left_bgr, self._lx[y0:y1], self._ly[y0:y1])
        gr = self._grey_rect(right_bgr, self._rx[y0:y1], self._ry[y0:y1])
        pad = self.pad
        gl = cv2.copyMakeBorder(gl, 0, 0, pad, 0, cv2.BORDER_REPLICATE)
        gr = cv2.copyMakeBorder(gr, 0, 0, pad, 0, cv2.BORDER_REPLICATE)
        disp = self.sgbm.compute(gl, gr)[:, pad:].astype(np.float32) / 16.0
        valid = disp > self.d_min
        if int(valid.sum()) < 200:
            why = f"no shape ROI: {int(valid.sum())} px of disparity"
            return ShapeRoi(None, None, why, None, 0), None
        Q = self.Q.copy()
        Q[:, 3] += y0 * Q[:, 1]  # the band's row 0 is the pair's row y0
        P = cv2.reprojectImageTo3D(disp, Q)
        plane, frac = (floor, 1.0) if floor is not None else self._floor(P[valid])
        if plane is None or frac < cfg.min_floor_fraction:
            why = f"no shape ROI: no floor plane ({frac:.0%} of the points on the best one)"
            return ShapeRoi(None, None, why, plane, 0), None
        n, c = plane[:3].astype(np.float32), np.float32(plane[3])
        height = np.where(valid, P @ n + c, np.float32(0.0))  # no disparity: taken for floor
        # the matcher's sub-pixel steps stripe the floor's height: averaged over a few pixels
        height = cv2.GaussianBlur(height, (0, 0), 1.0)
        z = np.where(valid, P[..., 2], 0.0)
        floor_min = np.maximum(cfg.min_height_m, cfg.noise_px * z * z / (self.f * self.baseline))
        raised = valid & (height > floor_min) & (height < cfg.max_height_m)
        boxes, near = self._regions(raised.astype(np.uint8), P[..., 2], disp)
        if not boxes:
            return ShapeRoi(None, None, NOTHING_RAISED, plane, 0), near
        w, h = self.size
        left: np.ndarray = np.zeros((h, w), np.uint8)
        right: np.ndarray = np.zeros((h, w), np.uint8)
        for box_l, box_r in boxes:
            to_pair = np.array([0.0, y0])
            cv2.fillConvexPoly(left, np.round(box_l + to_pair).astype(np.int32), 255)
            cv2.fillConvexPoly(right, np.round(box_r + to_pair).astype(np.int32), 255)
        bl = cv2.remap(left, *self._back[0], cv2.INTER_NEAREST)
        br = cv2.remap(right, *self._back[1], cv2.INTER_NEAREST)
        return ShapeRoi(bl, br, None, plane, len(boxes)), None

    def _grey_rect(self, bgr: np.ndarray, mx: np.ndarray, my: np.ndarray) -> np.ndarray:
        w, h = self.size
        grey = cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY)
        if grey.shape[1] != w or grey.shape[0] != h:
            grey = cv2.resize(grey, (w, h), interpolation=cv2.INTER_AREA)
        return cv2.remap(grey, mx, my, cv2.INTER_LINEAR)

    def _floor(self, pts: np.ndarray) -> tuple[np.ndarray | None, float]:
        """(4,) plane (unit n towards the camera, c) and the fraction of `pts` (float32) on it."""
        cfg = self.cfg
        n_pts = len(pts)
        rng = np.random.default_rng(0)  # the same draws for every pair: no history in a result
        sample = pts[rng.integers(0, n_pts, min(n_pts, 800))].astype(float)
        tri = sample[rng.integers(0, len(sample), (cfg.ransac_iters, 3))]
        n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        norm = np.linalg.norm(n, axis=1)
        ok = norm > 1e-9
        if not ok.any():
            return None, 0.0
        n = n[ok] / norm[ok, None]
        c = -np.einsum("ij,ij->i", n, tri[ok, 0])
        counts = (np.abs(sample @ n.T + c) < cfg.plane_tol_m).sum(axis=0)
        best = int(np.argmax(counts))
        inl = sample[np.abs(sample @ n[best] + c[best]) < cfg.plane_tol_m]
        if len(inl) < 10:
            return None, 0.0
        centre = inl.mean(axis=0)
        normal = np.linalg.svd(inl - centre, full_matrices=False)[2][2]
        cc = -float(normal @ centre)
        if cc < 0:  # the camera (the origin) on the positive side
            normal, cc = -normal, -cc
        on = np.abs(pts @ normal.astype(np.float32) + np.float32(cc)) < cfg.plane_tol_m
        frac = float(np.mean(on))
        return np.append(normal, cc), frac

    def _regions(
        self, raised: np.ndarray, depth: np.ndarray, disp: np.ndarray
    ) -> tuple[list[tuple[np.ndarray, np.ndarray]], tuple[int, int] | None]:
        """The long, pipe-wide regions of `raised` as ((4, 2) left, (4, 2) right) rectangles.

        With none kept, also the rows (first, end) spanned by the regions of at least
        `retry_min_area_px` (the near-misses; None when there is none; all rows when it is 0).
        Each region becomes the rectangle along its principal axis (2-98% of its extent),
        `inset` of its width across (the matcher's ragged, widened outline left out); the right
        image's corners are moved by the disparity fitted along the axis.
        """
        cfg = self.cfg
        raised = cv2.morphologyEx(raised, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
        n, labels, stats, _ = cv2.connectedComponentsWithStats(raised, connectivity=8)
        order = np.argsort(-stats[1:, cv2.CC_STAT_AREA]) + 1
        kept = []
        near = [i for i in order[: 4 * cfg.max_regions]
                if stats[i, cv2.CC_STAT_AREA] >= max(cfg.retry_min_area_px, 1)]  # fmt: skip
        for i in order[: 4 * cfg.max_regions]:
            if stats[i, cv2.CC_STAT_AREA] < cfg.min_area_px:
                break
            x, y, w, h = stats[i, :4]
            sub = labels[y : y + h, x : x + w] == i
            vs, us = np.nonzero(sub)
            uv = np.column_stack([us + x, vs + y]).astype(float)
            centre = uv.mean(axis=0)
            ev, vecs = np.linalg.eigh(np.cov((uv - centre).T))
            if ev[0] <= 0 or np.sqrt(ev[1] / ev[0]) < cfg.min_elongation:
                continue
            z = float(np.median(depth[y : y + h, x : x + w][sub]))
            width_px = np.sqrt(12.0 * ev[0])
            if not cfg.width_m[0] <= width_px * z / self.f <= cfg.width_m[1]:
                continue
            along, across = vecs[:, 1], vecs[:, 0]
            s = (uv - centre) @ along
            s0, s1 = np.percentile(s, [2.0, 98.0])
            d = disp[y : y + h, x : x + w][sub]
            a, b = np.polyfit(s, d, 1) if s1 > s0 else (0.0, float(np.median(d)))
            half = 0.5 * cfg.inset * width_px
            corners = [(s0, -half), (s1, -half), (s1, half), (s0, half)]
            box_l = np.array([centre + si * along + ti * across for si, ti in corners])
            shift = np.array([[a * si + b, 0.0] for si, _ in corners])
            kept.append((box_l, box_l - shift))
            if len(kept) == cfg.max_regions:
                break
        if not kept and cfg.retry_min_area_px == 0:
            return kept, (0, raised.shape[0])  # no gate: every row of the pair, every time
        if kept or not near:
            return kept, None
        top, bottom = stats[near, cv2.CC_STAT_TOP], stats[near, cv2.CC_STAT_HEIGHT]
        return kept, (int(top.min()), int((top + bottom).max()))


def predicted_pipe_mask(pred: PredictedLines, lut: np.ndarray, inset: float = 0.15) -> np.ndarray:
    """(h, w) bool: the pixels of a box whose undistorted points lie inside the predicted pipe.

    The tracked ROI of a pipe found without its colour: between the predicted limbs, `inset`
    of the predicted width in from each, and inside the predicted terminals.

    Args:
        pred: the predicted lines (undistorted full-resolution pixels, the pipe on their
            positive side).
        lut: (h, w, 2) undistorted full-resolution pixels of the box's pixels
            (`edges.profiles.undistortion_table`, cropped to the box).
        inset: fraction of the predicted width kept free along each limb.
    """
    uv1 = np.concatenate([lut, np.ones(lut.shape[:2] + (1,), lut.dtype)], axis=2)
    l0, l1 = (np.asarray(ln, float) for ln in pred.limbs)
    d0, d1 = uv1 @ l0.astype(np.float32), uv1 @ l1.astype(np.float32)
    width = np.percentile(d0 + d1, 50) if d0.size else 0.0  # the sum is the width inside
    margin = inset * max(float(width), 0.0)
    inside = (d0 > margin) & (d1 > margin)
    for t in pred.terminals:
        inside &= uv1 @ np.asarray(t, np.float32) > 0
    return inside
