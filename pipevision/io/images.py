"""Reading image files into BGR arrays, with errors that name the file."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from pipevision.errors import ImageError


def read_bgr(path: str | Path, bit_depth: int | None = None) -> np.ndarray:
    """(H, W, 3) uint8 BGR image from a file (grey images are expanded to 3 channels).

    Args:
        path: the image file.
        bit_depth: bits actually used by a 16-bit image (e.g. 12); None: guessed. Not used
            yet: 16-bit scaling by the real bit depth arrives with the image-input work.
    """
    del bit_depth  # pass-through until 16-bit scaling lands (issue 12, images)
    path = Path(path)
    if not path.is_file():
        raise ImageError(f"{path}: no such image file")
    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if img is None:
        raise ImageError(f"{path}: not a readable image; expected PNG, JPEG, ... (OpenCV imread)")
    return img
