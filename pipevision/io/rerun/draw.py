"""What `RerunLogger` draws, as plain arrays: undistorted images, segmentation masks, lines.

The camera panels show UNDISTORTED images (remapped with the camera's own K and size), so
that the rerun Pinhole, a pure pinhole model with that K, projects the 3D scene (pipe, arm,
frusta) onto the pixels that show it, corners included: rerun has no lens distortion. Image
lines, kept in undistorted pixels throughout pipevision (docs/frames.md), are straight there.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import cv2
import numpy as np

from pipevision.errors import ImageError

if TYPE_CHECKING:
    import rerun as rr

    from pipevision.camera import CameraModel
    from pipevision.stereo import StereoRig
    from pipevision.vision.detection import Detection

MaskClasses = Sequence[tuple[int, str, tuple[int, int, int, int]]]  # (id, label, RGBA) rows


class Undistorter:
    """Remaps one camera's raw images and masks to its undistorted pinhole image (same K, size).

    Args:
        camera: the `pipevision.camera.CameraModel` of the raw images.
    """

    def __init__(self, camera: CameraModel) -> None:
        self.camera = camera
        self._maps: tuple[Any, Any] = camera.undistort_maps()

    def _check(self, img: np.ndarray, what: str) -> None:
        h, w = img.shape[:2]
        cam = self.camera
        if (w, h) != (cam.width, cam.height):
            raise ImageError(
                f"rerun logging: {what} of camera {cam.name!r} is {w}x{h}, the calibration "
                f"is for {cam.width}x{cam.height}; pass the rig of these images (rig.scaled())"
            )

    def image(self, bgr: np.ndarray) -> np.ndarray:
        """The undistorted image of a raw (H, W[, 3]) uint8 image (bilinear; black outside)."""
        self._check(bgr, "an image")
        m1, m2 = self._maps
        out: np.ndarray = cv2.remap(bgr, m1, m2, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
        return out

    def labels(self, seg: np.ndarray) -> np.ndarray:
        """The undistorted (H, W) uint8 class image of a raw one (nearest; 0 outside)."""
        self._check(seg, "a mask")
        m1, m2 = self._maps
        out: np.ndarray = cv2.remap(seg, m1, m2, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT)
        return out


def segmentation(
    masks: dict[str, Any], side: str, shape: tuple[int, int], classes: MaskClasses
) -> np.ndarray | None:
    """(H, W) uint8 class image of one side's masks ("<side>/<class name>"), None if none.

    `classes` are (id, label, colour) rows; a mask is looked up by the label's first word in
    lower case ("roi", "arm"). Later classes are drawn over earlier ones.
    """
    seg = np.zeros(shape, np.uint8)
    found = False
    for cls, label, _ in classes:
        m = masks.get(f"{side}/{label.split()[0].lower()}")
        if cls > 0 and m is not None:
            seg[np.asarray(m, bool)] = cls
            found = True
    return seg if found else None


def mask_png(seg: np.ndarray, classes: MaskClasses) -> bytes:
    """An RGBA PNG of a (H, W) uint8 class image, coloured by `classes` (id, label, RGBA) rows.

    Masks are mostly empty: as PNG they take a few kB, in the file and in the viewer's memory
    (a segmentation image holds H x W bytes there, ~90% of a demo recording's data).
    """
    lut = np.zeros((256, 4), np.uint8)
    for cls, _, rgba in classes:
        lut[cls] = rgba
    rgba_img = lut[seg]
    ok, png = cv2.imencode(".png", rgba_img[:, :, [2, 1, 0, 3]])  # OpenCV writes BGRA
    assert ok, "PNG encoding of a uint8 RGBA image cannot fail"
    return bytes(png.tobytes())


def axis_lines(
    axis_point: np.ndarray, axis_dir: np.ndarray, rig: StereoRig, kind: str = "axis"
) -> dict[str, Any]:
    """Image lines of a 3D line in `cam` (a pipe axis), for `RerunLogger.log_frame(lines=...)`.

    Args:
        axis_point: (3,) a point of the line in `cam` [m].
        axis_dir: (3,) its direction.
        rig: the stereo rig (`K` of each camera, `T_right_left`).
        kind: the line kind in the keys.

    Returns:
        "left/<kind>", "right/<kind>": (1, 3) homogeneous lines in undistorted pixels, scaled so
        that (a, b) is a unit normal (a u + b v + c = signed distance [px]).
    """
    X1 = np.asarray(axis_point, float).reshape(3)
    X2 = X1 + np.asarray(axis_dir, float).reshape(3)
    out = {}
    for side, cam, T in (("left", rig.left, np.eye(4)), ("right", rig.right, rig.T_right_left)):
        P1, P2 = (T[:3, :3] @ X + T[:3, 3] for X in (X1, X2))
        n = np.cross(P1, P2)  # normal of the plane through the line and the camera centre
        line = np.linalg.solve(np.asarray(cam.K, float).T, n)  # l = K^-T n
        out[f"{side}/{kind}"] = (line / np.linalg.norm(line[:2])).reshape(1, 3)
    return out


def line_segment(line: np.ndarray, width: int, height: int) -> np.ndarray | None:
    """(2, 2) end points (u, v) [px] of the line (a, b, c) inside a width x height image.

    None when the line misses the image (by more than a pixel).
    """
    a, b, c = (float(x) for x in np.asarray(line, float).reshape(3))
    pts = []
    for u in (0.0, float(width)):
        if abs(b) > 1e-12:
            pts.append((u, -(a * u + c) / b))
    for v in (0.0, float(height)):
        if abs(a) > 1e-12:
            pts.append((-(b * v + c) / a, v))
    inside = np.array(
        [p for p in pts if -1 <= p[0] <= width + 1 and -1 <= p[1] <= height + 1]
    ).reshape(-1, 2)
    if len(inside) < 2:
        return None
    p0 = inside[0]
    p1 = inside[int(np.argmax(np.linalg.norm(inside - p0, axis=1)))]
    if np.linalg.norm(p1 - p0) < 1e-9:  # touches a corner only
        return None
    return np.array([p0, p1])


def quat_z_to(d: np.ndarray) -> list[float]:
    """quat_xyzw of the shortest rotation taking +z onto the unit vector d."""
    z = np.array([0.0, 0.0, 1.0])
    c = float(np.dot(z, d))
    if c < -1 + 1e-12:
        return [1.0, 0.0, 0.0, 0.0]
    axis = np.cross(z, d)
    q = np.array([*axis, 1.0 + c])
    return (q / np.linalg.norm(q)).tolist()


def cylinder(
    center: np.ndarray, d: np.ndarray, length: float, radius: float, color: tuple
) -> rr.Cylinders3D:
    """A wireframe cylinder of `length` and `radius` [m] about the direction `d` at `center`."""
    import rerun as rr  # here only: `pipevision detect --save-overlay` draws without rerun

    d = np.asarray(d, float) / np.linalg.norm(d)
    return rr.Cylinders3D(
        lengths=[length],
        radii=[radius],
        centers=[np.asarray(center, float)],
        quaternions=[rr.Quaternion(xyzw=quat_z_to(d))],
        colors=[color],
        fill_mode="MajorWireframe",
    )


def detection_overlays(
    detection: Detection | None, shape: tuple[int, int]
) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """(masks, lines) of a pipeline `Detection` for `RerunLogger.log_frame` (empty for None).

    The ROI and arm masks of `detection.stereo2d` (resized to `shape` (H, W), raw image pixels;
    a tracked image's ROI covers its band box and is placed in the image) and the limb and
    terminal lines of each image.
    """
    masks: dict[str, np.ndarray] = {}
    lines: dict[str, np.ndarray] = {}
    if detection is None:
        return masks, lines
    s2d = detection.stereo2d

    def resized(mask: np.ndarray) -> np.ndarray:
        m = cv2.resize(np.asarray(mask, np.uint8), shape[::-1], interpolation=cv2.INTER_NEAREST)
        return m.astype(bool)

    for side, d, arm in zip(("left", "right"), (s2d.left, s2d.right), s2d.arm_masks, strict=True):
        if arm is not None:
            masks[f"{side}/arm"] = resized(arm)
        masks[f"{side}/roi"] = resized(d.roi.whole_mask())
        if d.lines is not None:
            pl = d.lines
            ls = [pl.upper.line, pl.lower.line, *(t.line for t in pl.terminals)]
            lines[f"{side}/fitted"] = np.asarray(ls, float)
    return masks, lines
