"""One limb of a rejected stereo hypothesis found again where the other three put it (issue 25).

The pair's four limb lines (two per camera) must be tangent to one cylinder of the known
radius (`Pipeline._axis`, the RMS test). On a white or grey pipe one of the four is often
wrong while the other three are right: a grout line of the tiles stronger than the real limb,
the lit top of a white pipe on a pale floor all but invisible, the lower limb on the shading
terminator a few pixels inside the silhouette. The whole hypothesis is then rejected.

`repair_limbs` tries, for each limb in turn: the axis of the other three tangent planes and
the known radius (`cylinder.fit_axis`: three planes determine it with two degrees of freedom
left, whose RMS must be small), that camera's two limb lines imaged from it
(`true_lines.true_limb_lines`), and the tracking mode's band search around them
(`PipeDetector2D.track`: a narrow band of `band_px` on each side, the ROI of the kind the
image's lines came from, the image's own grey-world gains). The dropped limb is replaced by
the band's line, which must run along at least half as much of the pipe as its partner, and
the four planes are tested again as before, then held to the small RMS. The same is tried
for the same limb in both images (a white pipe's lit top on a pale floor, or its lower limb
on the shading terminator, looks alike to both cameras), and for both limbs of one image,
from the other image's pair: two planes leave no degree of freedom to check them, so there
the found limbs must also be stronger edges (summed contrast) than those they replace. Of
the repairs that pass, the one whose planes fit best is kept; none passing, the hypothesis
stays rejected. An axis the test accepts, its planes missing it by more than half the test's
limit (`LOOSE`), is repaired the same way (a wrong limb within the limit); none passing, it
stays as it was. Measured: `tools/bench_any_pipe.py`, docs/detection.md.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from pipevision.errors import DegenerateGeometry
from pipevision.vision.edges.band_search import BandConfig, PredictedLines
from pipevision.vision.edges.types import PipeLines
from pipevision.vision.image.detect2d import StereoDetection2D, StereoDetector2D
from pipevision.vision.pose.cylinder import Axis, fit_axis
from pipevision.vision.pose.line_plane import CameraPlanes, line_plane
from pipevision.vision.pose.true_lines import axis_in_camera, true_limb_lines

#: the pipeline's axis test of a pair's lines: (axis or None, failed stage, reason)
AxisTest = Callable[[StereoDetection2D], tuple[Axis | None, str | None, str | None]]


#: the limbs (image: 0 left, 1 right; limb: 0 upper, 1 lower) each repair finds again: one of
#: the four, the same limb in both images, both limbs of one image
DROPS = (((0, 0),), ((0, 1),), ((1, 0),), ((1, 1),), ((0, 0), (1, 0)), ((0, 1), (1, 1)),
         ((0, 0), (0, 1)), ((1, 0), (1, 1)))  # fmt: skip


@dataclass(frozen=True)
class _Pair:
    """What a repair searches: the frame's images and rejected lines, the rig, the band."""

    detector: StereoDetector2D
    images: tuple[np.ndarray, np.ndarray]
    s2d: StereoDetection2D
    cams: tuple[CameraPlanes, CameraPlanes]
    radius_m: float
    band: BandConfig

    def search(self, axis: Axis, right: int) -> PipeLines | None:
        """Image `right`'s limb pair found in the bands around the lines `axis` predicts."""
        d = (self.s2d.left, self.s2d.right)[right]
        assert d.lines is not None
        cam = self.cams[right]
        T_camx_cam = np.eye(4)
        T_camx_cam[:3, :3], T_camx_cam[:3, 3] = cam.R.T, -cam.R.T @ cam.centre
        p, u = axis_in_camera(T_camx_cam, axis.point, axis.direction)
        try:
            up, lo = true_limb_lines(cam.K, p, u, self.radius_m)
        except DegenerateGeometry:  # (the camera inside the cylinder)
            return None
        extent = np.vstack([d.lines.upper.endpoints, d.lines.lower.endpoints])
        terminals = tuple(t.line for t in d.lines.terminals)
        pred = PredictedLines((up, lo), terminals, extent, self.band.band_px)
        det = self.detector.detectors[right]
        det.tracked_roi = d.diagnostics.roi_mode  # the band's ROI of the kind the lines came from
        arm = self.s2d.arm_masks[right]
        return det.track(self.images[right], arm, pred, self.band, d.diagnostics.gains).lines


#: an axis the test accepts is repaired too when its planes miss it by more than this fraction
#: of the test's limit (`PipelineConfig.max_axis_rms_m`): a wrong limb within the limit
LOOSE = 0.5


def needs_repair(
    axis: Axis | None, failed: str | None, s2d: StereoDetection2D, band_px: float, max_rms_m: float
) -> bool:
    """True when a repair is worth trying (`band_px` > 0: repairs on).

    Both images have limbs, and the axis test of their four planes rejected them or accepted
    them loosely (`LOOSE`; `max_rms_m`: the test's limit).
    """
    if band_px <= 0 or not s2d.found:
        return False
    loose = axis is not None and axis.n_planes == 4 and axis.rms_m > LOOSE * max_rms_m
    return failed == "axis" or loose


def repair_limbs(
    detector: StereoDetector2D,
    images: tuple[np.ndarray, np.ndarray],
    s2d: StereoDetection2D,
    cams: tuple[CameraPlanes, CameraPlanes],
    radius_m: float,
    max_rms_m: float,
    band_px: float,
    test: AxisTest,
) -> tuple[StereoDetection2D, Axis] | None:
    """The pair's lines with one limb (or two: `DROPS`) found again; None: no repair.

    Args:
        detector: the pipeline's 2D stages (each camera's band search).
        images: the raw (left, right) images of the frame.
        s2d: the rejected 2D detections, both images with a limb pair.
        cams: the cameras' intrinsics and poses in `cam`.
        radius_m: the known pipe radius [m].
        max_rms_m: the kept planes must miss their axis by no more (RMS) [m], and the
            repaired four theirs.
        band_px: half-width of the band searched around a predicted limb [px].
        test: the pipeline's axis test, run on each repaired pair.
    """
    dets = [s2d.left, s2d.right]
    lines = [(d.lines.upper, d.lines.lower) for d in dets if d.lines is not None]
    if len(lines) != 2:
        return None
    limbs = [(r, j) for r in (0, 1) for j in (0, 1)]
    P = np.array([line_plane(lines[r][j], cams[r])[0] for r, j in limbs])
    C = np.array([cams[r].centre for r, _ in limbs])
    band = BandConfig(band_px=band_px, first_band_px=band_px)
    pair = _Pair(detector, images, s2d, cams, radius_m, band)
    best: tuple[float, StereoDetection2D, Axis] | None = None
    for drop in DROPS:
        keep = [k for k, rj in enumerate(limbs) if rj not in drop]
        kept = fit_axis(P[keep], radius_m, centres=C[keep], refit_radius=False)
        if kept is None or kept.rms_m > max_rms_m:
            continue
        new, gain = list(dets), 0.0
        found = {r: pair.search(kept, r) for r in {r for r, _ in drop}}
        for right, j in drop:
            d, fit = new[right], found[right]
            if fit is None or d.lines is None:
                break
            limb, partner = (fit.upper, fit.lower)[j], lines[right][1 - j]
            if len(drop) == 1 and limb.n_points < 0.5 * partner.n_points:
                break  # (one limb: the band's edge along as much of the pipe as its partner's)
            gain += limb.contrast - lines[right][j].contrast
            two = replace(d.lines, upper=limb) if j == 0 else replace(d.lines, lower=limb)
            new[right] = replace(d, lines=two)
        else:
            if len(drop) == 2 and gain < 0:  # two kept planes (dof 0) checked nothing: the
                continue  # found limbs must be stronger edges than those they replace
            cand = replace(s2d, left=new[0], right=new[1])
            axis, _, _ = test(cand)
            if axis is not None and axis.rms_m <= max_rms_m:
                if best is None or axis.rms_m < best[0]:
                    best = (axis.rms_m, cand, axis)
    return None if best is None else (best[1], best[2])
