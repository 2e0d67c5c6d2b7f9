"""One image's arm mask for one joint state, computed only where a stage asks for it.

The full-frame detection needs the whole image's mask (`ArmView.full`); tracking only the band
box's (`ArmView.box`: `ArmMasker.box_mask`, a fraction of the cost, and conservative: it covers
the full-resolution mask there). The link vertices of the
joint state are placed once per stereo pair and shared by both images' views; every mask
computed is kept, and its time counted (`ms`). `used` is the mask the stages saw: the whole
image's when it was computed, else the boxes' (zero elsewhere). `ArmMasks` makes them per
joint state, and keeps the last whole masks (the arm still: computed once).
"""

from __future__ import annotations

import time
from collections.abc import Callable

import cv2
import numpy as np

from pipevision.camera import CameraModel
from pipevision.errors import ImageError
from pipevision.vision.image.armmask import ArmMasker

Box = tuple[int, int, int, int]


class ArmView:
    """The arm mask of one image (at ROI resolution), by box or whole, computed on demand.

    Args:
        shape: (h, w) of the ROI-resolution image.
        full: computes the whole image's (h, w) bool mask.
        box: computes a box's (y1 - y0, x1 - x0) bool mask (None: cropped from `full`).
    """

    def __init__(
        self,
        shape: tuple[int, int],
        full: Callable[[], np.ndarray],
        box: Callable[[Box], np.ndarray] | None = None,
    ) -> None:
        self.shape = shape
        self._full_fn, self._box_fn = full, box
        self._full: np.ndarray | None = None
        self._boxes: dict[Box, np.ndarray] = {}
        self.ms = 0.0  # time spent computing masks [ms]

    @classmethod
    def of_array(cls, mask: np.ndarray) -> ArmView:
        """A view of a mask already computed (nothing to time)."""
        view = cls(mask.shape[:2], lambda: mask)
        view._full = mask
        return view

    def full(self) -> np.ndarray:
        """(h, w) bool mask of the whole image (read-only)."""
        if self._full is None:
            t = time.perf_counter()
            self._full = self._full_fn()
            self._full.setflags(write=False)
            self.ms += (time.perf_counter() - t) * 1e3
        return self._full

    def box(self, box: Box) -> np.ndarray:
        """(y1 - y0, x1 - x0) bool mask of the box (x0, y0, x1, y1) (read-only)."""
        x0, y0, x1, y1 = box
        if self._box_fn is None:
            return self.full()[y0:y1, x0:x1]
        if box not in self._boxes:
            t = time.perf_counter()
            m = self._box_fn(box)
            m.setflags(write=False)
            self._boxes[box] = m
            self.ms += (time.perf_counter() - t) * 1e3
        return self._boxes[box]

    @property
    def used(self) -> np.ndarray:
        """(h, w) bool: the whole mask if computed, else the boxes' (zero elsewhere)."""
        if self._full is not None:
            return self._full
        if not self._boxes:
            return np.zeros(self.shape, bool)
        out = np.zeros(self.shape, bool)
        for (x0, y0, x1, y1), m in self._boxes.items():
            out[y0:y1, x0:x1] |= m
        return out


Key = tuple[bytes, bytes | None]


class ArmMasks:
    """Both images' arm masks by joint state: whole (the last kept), or views (`ArmView`).

    Args:
        masker: the arm masker.
        cameras: the left and right ROI-resolution cameras.
        T_cam_camx: each camera's pose in the left camera `cam`.
        scale: the ROI resolution relative to full resolution.
    """

    def __init__(
        self,
        masker: ArmMasker,
        cameras: tuple[CameraModel, CameraModel],
        T_cam_camx: tuple[np.ndarray, np.ndarray],
        scale: float,
    ) -> None:
        self.masker, self.cameras, self.T_cam_camx, self.scale = masker, cameras, T_cam_camx, scale
        # the last whole masks: plain (the detection's), conservative (tracking's)
        self._masks: list[tuple[Key, tuple[np.ndarray, np.ndarray]] | None] = [None, None]
        self._views_key: Key | None = None  # the joint state of the last views

    @staticmethod
    def key(q_arm: np.ndarray, q_fingers: np.ndarray | float | None) -> tuple[np.ndarray, Key]:
        """The joint angles as floats, and the cache key of the joint state."""
        q = np.asarray(q_arm, float)
        return q, (q.tobytes(), None if q_fingers is None else np.asarray(q_fingers).tobytes())

    def masks(
        self,
        q_arm: np.ndarray,
        q_fingers: np.ndarray | float | None = None,
        conservative: bool = False,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Both images' whole (h, w) bool masks (read-only; the last joint state's kept).

        `conservative`: tracking's, which covers the full-resolution mask (`ArmMasker.box_mask`).
        """
        q, key = self.key(q_arm, q_fingers)
        conservative = conservative and self.masker.cfg.coarse_px > 0  # else the same masks
        kept = self._masks[conservative]
        if kept is not None and kept[0] == key:
            return kept[1]
        placed = self.masker.placed(q, q_fingers)
        ml, mr = (
            self.masker.mask_from_outlines(
                self.masker.outlines(q, q_fingers, T, cam, placed), cam, self.scale, conservative
            )
            for cam, T in zip(self.cameras, self.T_cam_camx, strict=True)
        )
        for m in (ml, mr):
            m.setflags(write=False)
        self._masks[conservative] = (key, (ml, mr))
        return ml, mr

    def views(
        self, q_arm: np.ndarray, q_fingers: np.ndarray | float | None = None
    ) -> tuple[ArmView, ArmView]:
        """Both images' views of one joint state (whole: the detection's; boxes: tracking's).

        The joint state of the last views again (the arm still): boxes cut from the whole
        conservative masks, computed once and kept; a new one (the arm moving): each box
        computed alone (`ArmMasker.box_mask`).
        """
        q, key = self.key(q_arm, q_fingers)
        still = key == self._views_key
        self._views_key = key
        placed: list[tuple[np.ndarray, np.ndarray]] = []  # placed on the first box, for both

        def view(side: int) -> ArmView:
            cam, T = self.cameras[side], self.T_cam_camx[side]

            def box(b: Box) -> np.ndarray:
                if still:
                    x0, y0, x1, y1 = b
                    return self.masks(q, q_fingers, conservative=True)[side][y0:y1, x0:x1]
                if not placed:
                    placed.append(self.masker.placed(q, q_fingers))
                return self.masker.box_mask(placed[0], cam, b, T, self.scale)

            return ArmView((cam.height, cam.width), lambda: self.masks(q, q_fingers)[side], box)

        return view(0), view(1)


def arm_at_roi(
    arm_mask: np.ndarray | None, camera: CameraModel, roi_camera: CameraModel
) -> np.ndarray | None:
    """An arm mask at ROI resolution: as given, or resized from full resolution."""
    if arm_mask is None:
        return None
    m = np.asarray(arm_mask, dtype=bool)
    rc, cam = roi_camera, camera
    if m.shape == (rc.height, rc.width):
        return m
    if m.shape == (cam.height, cam.width):
        small = cv2.resize(m.astype(np.uint8), (rc.width, rc.height), interpolation=cv2.INTER_AREA)
        return small > 0
    raise ImageError(
        f"arm mask is {m.shape[1]}x{m.shape[0]}; expected {rc.width}x{rc.height} (ROI) "
        f"or {cam.width}x{cam.height} (full resolution)"
    )


def as_view(
    arm_mask: np.ndarray | ArmView | None, camera: CameraModel, roi_camera: CameraModel
) -> ArmView | None:
    """A view of an arm mask (an array at ROI or full resolution, a view, or None)."""
    if arm_mask is None or isinstance(arm_mask, ArmView):
        return arm_mask
    m = arm_at_roi(arm_mask, camera, roi_camera)
    return None if m is None else ArmView.of_array(m)
