"""Reading image files into BGR arrays, with errors that name the file.

`read_bgr` is the one door through which image files enter the vision pipeline (`detect`, image
folders). It refuses what the pipeline cannot use instead of handing it a wrong image:

- grey images (one channel, or three equal channels): the HSV pipe ROI needs colour;
- truncated JPEG and PNG files: OpenCV decodes them with only a libjpeg warning on stderr and
  fills the missing rows with grey, so the end of the file is checked here (JPEG: an EOI marker
  FFD9 after the last scan; PNG: the IEND chunk);
- anything but 8- and 16-bit integer samples.

16-bit images are scaled to 8 bits by their real bit depth: 12-bit data in a 16-bit PNG
(0..4095) maps 4095 to 255, not to 16. Pass `bit_depth`; when it is None it is guessed from the
image's maximum (the smallest of 8, 10, 12, 14, 16 bits that holds it) and a `BitDepthWarning`
(a `UserWarning`, through `warnings.warn`) names the file and the guess. A dark image can make the
guess too small (and so the image too bright): say the depth when you know it.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import cv2
import numpy as np

from pipevision.errors import ImageError, UsageError

_JPEG_SOI, _JPEG_SOS, _JPEG_EOI = b"\xff\xd8", b"\xff\xda", b"\xff\xd9"
_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
_PNG_IEND = b"IEND\xaeB`\x82"  # the IEND chunk type and its (constant) CRC
_GUESSED_DEPTHS = (8, 10, 12, 14, 16)


class BitDepthWarning(UserWarning):
    """A 16-bit image was scaled by a bit depth guessed from its maximum value."""


def read_bgr(path: str | Path, bit_depth: int | None = None) -> np.ndarray:
    """Read a colour image file as (H, W, 3) uint8 BGR.

    Args:
        path: an image file (PNG, JPEG, TIFF, BMP, ... anything OpenCV decodes).
        bit_depth: significant bits of a 16-bit image's samples (1-16, e.g. 12 for a 12-bit
            camera); None guesses it from the maximum value and warns (BitDepthWarning).
            Ignored for 8-bit images.

    Returns:
        (H, W, 3) uint8 BGR image (an alpha channel is dropped).

    Raises:
        UsageError: bit_depth is not an integer in 1..16.
        ImageError: the file is missing, unreadable, truncated, grey, or holds samples
            that are not 8- or 16-bit integers, or values above `bit_depth`.
    """
    if bit_depth is not None and (
        isinstance(bit_depth, bool) or not isinstance(bit_depth, int) or not 1 <= bit_depth <= 16
    ):
        raise UsageError(f"bit depth (--bit-depth) must be an integer 1-16, got {bit_depth!r}")
    path = Path(path)
    if not path.is_file():
        raise ImageError(f"{path}: no such image file")
    try:
        data = path.read_bytes()
    except OSError as err:
        raise ImageError(f"{path}: cannot be read ({err.strerror or err})") from err
    if not data:
        raise ImageError(f"{path}: empty file (0 bytes); expected a PNG, JPEG, TIFF, ... image")
    _check_complete(data, path)
    # ANYDEPTH keeps 16 bits, ANYCOLOR keeps grey as grey (so it can be refused); both still
    # apply the EXIF orientation, as cv2.imread does for calibration images.
    try:
        img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_ANYDEPTH | cv2.IMREAD_ANYCOLOR)
    except cv2.error:
        img = None
    if img is None:
        raise ImageError(
            f"{path}: not a readable image ({len(data)} bytes); expected PNG, JPEG, TIFF, ... "
            "(OpenCV imdecode)"
        )
    bgr = _three_channels(img, path)
    if bgr.dtype == np.uint16:
        bgr = _to_8bit(bgr, path, bit_depth)
    elif bgr.dtype != np.uint8:
        raise ImageError(
            f"{path}: holds {bgr.dtype} samples; expected an 8- or 16-bit integer image "
            "(convert float or 32-bit images to 8 or 16 bits first)"
        )
    _check_colour(bgr, path)
    return np.ascontiguousarray(bgr)


def _check_complete(data: bytes, path: Path) -> None:
    """Raise ImageError when a JPEG or PNG file ends early (other formats: OpenCV decides)."""
    if data.startswith(_JPEG_SOI):
        last_scan = data.rfind(_JPEG_SOS)
        if last_scan < 0 or data.find(_JPEG_EOI, last_scan) < 0:
            raise ImageError(
                f"{path}: truncated JPEG ({len(data)} bytes, no end-of-image marker FFD9 after "
                "the image data); the file was cut short: copy or export it again"
            )
    elif data.startswith(_PNG_SIGNATURE) and data.rfind(_PNG_IEND) < 0:
        raise ImageError(
            f"{path}: truncated PNG ({len(data)} bytes, no IEND chunk); the file was cut short: "
            "copy or export it again"
        )


def _grey_error(path: Path, what: str) -> ImageError:
    return ImageError(
        f"{path}: {what}; pipevision needs colour BGR images: the pipeline's HSV ROI finds the "
        "pipe by its colour. Use the colour (debayered) images of the camera, not mono ones"
    )


def _three_channels(img: np.ndarray, path: Path) -> np.ndarray:
    channels = 1 if img.ndim == 2 else img.shape[2]
    if channels == 1:
        raise _grey_error(path, "is a grey (one-channel) image")
    if channels == 4:
        return img[:, :, :3]
    if channels != 3:
        raise ImageError(f"{path}: has {channels} channels; expected a 3-channel BGR image")
    return img


def _check_colour(bgr: np.ndarray, path: Path) -> None:
    """Refuse a three-channel image whose channels are equal (grey saved as colour).

    A uniform image (all pixels alike, e.g. a covered lens) is let through: it is a valid,
    if empty, view.
    """
    b, g, r = bgr[:, :, 0], bgr[:, :, 1], bgr[:, :, 2]
    if np.array_equal(b, g) and np.array_equal(g, r) and b.min() != b.max():
        raise _grey_error(path, "is a grey image stored with three equal channels")


def guess_bit_depth(max_value: int) -> int:
    """The smallest common sensor bit depth (8, 10, 12, 14 or 16) that holds `max_value`."""
    return next(b for b in _GUESSED_DEPTHS if max_value < 1 << b)


def _to_8bit(img16: np.ndarray, path: Path, bit_depth: int | None) -> np.ndarray:
    """Scale a uint16 image of `bit_depth` significant bits to uint8 (full scale to 255)."""
    max_value = int(img16.max())
    if bit_depth is None:
        bit_depth = guess_bit_depth(max_value)
        warnings.warn(
            f"{path}: 16-bit image with no bit depth given; its maximum {max_value} suggests "
            f"{bit_depth}-bit data, scaled so {(1 << bit_depth) - 1} is 255; pass the camera's "
            "bit depth (--bit-depth) to say it",
            BitDepthWarning,
            stacklevel=3,
        )
    full_scale = (1 << bit_depth) - 1
    if max_value > full_scale:
        raise ImageError(
            f"{path}: holds values up to {max_value}, above {full_scale}, the largest "
            f"{bit_depth}-bit value; pass the image's real bit depth (--bit-depth), e.g. "
            f"{guess_bit_depth(max_value)}"
        )
    scaled = img16.astype(np.float32) * np.float32(255.0 / full_scale)
    return np.rint(scaled).astype(np.uint8)
