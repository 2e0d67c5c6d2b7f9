"""`detect --save-overlay`: what the pipeline saw, drawn on both images, to see why it failed.

Both images undistorted (the lines are straight there) side by side: the region of interest
(green tint), the arm's mask (red tint), the kept edge points of each limb (yellow dots), the
fitted limb and terminal lines (cyan), the pipe's axis projected into each image (magenta), and
a caption with the outcome or the failing stage's reason and the settings that govern it.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from pipevision.errors import ArgumentError, OutputError, UsageError
from pipevision.stereo import StereoRig
from pipevision.user_files import check_output_file
from pipevision.vision.detection import Detection
from pipevision.vision.frame import StereoFrame

ROI_BGR, ARM_BGR = (0, 200, 0), (0, 0, 220)
EDGE_BGR, LINE_BGR, AXIS_BGR = (0, 230, 255), (255, 255, 0), (255, 0, 255)
# the settings a failing stage answers to (`pipevision config --defaults` prints them all)
STAGE_SETTINGS = {
    "roi": "detect2d.roi.* (roi.mode, hue_min/hue_max, sat_min, val_min, min_area_px)",
    "edges": "detect2d.edges.* (min_chroma, the edge thresholds)",
    "lines": "detect2d.roi.* and detect2d.edges.*",
    "axis": "radius_m, max_axis_rms_m",
    "end": "detect2d.edges.* (terminals), pipe_frame.*",
}


def overlay_image(frame: StereoFrame, detection: Detection, rig: StereoRig) -> np.ndarray:
    """(H, 2 W, 3) uint8 BGR: the left and right overlays side by side (module docstring)."""
    from pipevision.io.rerun.draw import Undistorter, axis_lines, detection_overlays, line_segment

    h, w = frame.left.shape[:2]
    thick, font = max(1, round(w / 640)), max(0.35, w / 1600)
    masks, lines = detection_overlays(detection, (h, w))
    if detection.axis_point is not None and detection.axis is not None:
        lines.update(axis_lines(detection.axis_point, detection.axis.direction, rig))
    s2d = detection.stereo2d
    panels = []
    for side, cam, img, d in (
        ("left", rig.left, frame.left, s2d.left),
        ("right", rig.right, frame.right, s2d.right),
    ):
        und = Undistorter(cam)
        out = und.image(img).astype(np.float32)
        for key, bgr in ((f"{side}/roi", ROI_BGR), (f"{side}/arm", ARM_BGR)):
            if key in masks:
                m = und.labels(masks[key].astype(np.uint8)).astype(bool)
                out[m] = 0.6 * out[m] + 0.4 * np.asarray(bgr, np.float32)
        out8 = np.clip(out, 0, 255).astype(np.uint8)
        if d.lines is not None:
            for limb in (d.lines.upper, d.lines.lower):
                for u, v in np.asarray(limb.points if limb.points is not None else []):
                    cv2.circle(out8, (round(u), round(v)), thick, EDGE_BGR, -1)
        for kind, bgr in (("fitted", LINE_BGR), ("axis", AXIS_BGR)):
            for line in lines.get(f"{side}/{kind}", []):
                seg = line_segment(line, w, h)
                if seg is not None:
                    p0, p1 = (tuple(int(round(x)) for x in p) for p in seg)
                    cv2.line(out8, p0, p1, bgr, thick, cv2.LINE_8)
        why = "found" if d.found else (d.diagnostics.reason or "not found")
        cv2.putText(out8, f"{side}: {why}"[:90], (4, round(30 * font)), cv2.FONT_HERSHEY_SIMPLEX,
                    font, (255, 255, 255), thick, cv2.LINE_AA)  # fmt: skip
        panels.append(out8)
    return np.hstack(panels)


def check_overlay_file(path: Path, inputs: list[str], flag: str = "--save-overlay") -> None:
    """Check an overlay's path before the work.

    Raises:
        UsageError: the path is one of the `inputs`, or not a .png or .jpg name.
        OutputError: it cannot be written.
    """
    if path.suffix.lower() not in (".png", ".jpg", ".jpeg"):
        raise UsageError(f"{flag} {path}: give a .png or .jpg file name")
    for name in inputs:
        if Path(name).exists() and path.exists() and path.samefile(name):
            raise UsageError(f"{flag} {path} is an input image: it would be overwritten")
    check_output_file(path, flag, "a .png or .jpg path in a writable folder")


def save_overlay(
    path: str | Path,
    frame: StereoFrame,
    detection: Detection,
    rig: StereoRig,
    flag: str = "--save-overlay",
) -> Path:
    """Write `overlay_image` to `path` (a .png or .jpg); returns the path.

    Raises:
        OutputError: the file cannot be written.
    """
    p = Path(path)
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
        ok = cv2.imwrite(str(p), overlay_image(frame, detection, rig))
    except (OSError, cv2.error) as err:
        raise OutputError(f"{flag} {p}: cannot write it ({err})") from err
    if not ok:
        raise OutputError(f"{flag} {p}: cannot write it (a .png or .jpg in a writable folder)")
    return p


OVERLAY_ROWS = "misses, all or every:N"  # process-bag --save-overlays


def parse_overlay_rows(text: str) -> int:
    """process-bag --save-overlays ROWS as N: draw every N-th pair (all: 1; 0: the misses).

    `misses` draws the pairs without a detection; `every:N` those with seq % N == 0.

    Raises:
        ArgumentError: not one of OVERLAY_ROWS.
    """
    if text == "misses":
        return 0
    if text == "all":
        return 1
    kind, _, n = text.partition(":")
    if kind == "every" and n.isdigit() and int(n) >= 1:
        return int(n)
    raise ArgumentError(f"expected {OVERLAY_ROWS} (N >= 1, e.g. every:10), got {text!r}")


def overlay_wanted(rows: str | None, seq: int, detected: bool) -> bool:
    """Whether process-bag --save-overlays ROWS draws the pair `seq` (`parse_overlay_rows`)."""
    if rows is None:
        return False
    every = parse_overlay_rows(rows)
    return not detected if every == 0 else seq % every == 0


def settings_hint(detection: Detection) -> str:
    """The settings that govern the stage a detection failed at ("" when it did not fail).

    A failure of the 2D stage ("lines") is told by each image's own failing stage (roi, edges).
    """
    if detection.failed_stage is None:
        return ""
    s2d = detection.stereo2d
    stages = [d.diagnostics.stage for d in (s2d.left, s2d.right) if not d.found]
    hints = dict.fromkeys(STAGE_SETTINGS[s] for s in stages if s in STAGE_SETTINGS)
    return "; ".join(hints) or STAGE_SETTINGS.get(detection.failed_stage, "")
