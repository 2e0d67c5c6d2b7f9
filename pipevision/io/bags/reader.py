"""Opening bags and decoding their messages.

AnyReader opened with clear errors (`open_bag`, `open_reader`), Image and CompressedImage to BGR
(rosbags-image, row padding removed), CameraInfo fields, and the allocator setting that keeps
raw image buffers cheap (`keep_large_buffers`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.highlevel import AnyReader
from rosbags.image import ImageError as RosImageError
from rosbags.image import message_to_cvimage

from pipevision.errors import BagFormatError
from pipevision.io.bags.sniff import repair_hint, why_not_a_bag


def decode_image(msg: Any, where: str) -> np.ndarray:
    """A sensor_msgs Image or CompressedImage as (H, W, 3) uint8 BGR, via rosbags-image."""
    try:
        if not hasattr(msg, "format"):
            msg = _unpadded(msg)
        img = message_to_cvimage(msg, "bgr8")
    except (RosImageError, AssertionError, ValueError, TypeError) as err:
        enc = getattr(msg, "format", None) or getattr(msg, "encoding", "?")
        raise BagFormatError(
            f"{where}: cannot decode image with encoding/format {enc!r} ({err or 'no data'}); "
            "expected an 8/16-bit mono, colour or Bayer Image or a JPEG/PNG CompressedImage"
        ) from err
    img = np.asarray(img)
    if img.ndim == 2:  # a grey JPEG/PNG decodes to one channel: repeat it
        img = np.repeat(img[:, :, None], 3, axis=2)
    if img.dtype != np.uint8:  # a 16-bit PNG: keep the top byte
        img = (img // 257).astype(np.uint8) if img.dtype == np.uint16 else img.astype(np.uint8)
    return np.ascontiguousarray(img[:, :, :3])


def _unpadded(msg: Any) -> Any:
    """The Image with row padding (step > width * pixel size) removed; rosbags-image needs it."""
    height, step = int(msg.height), int(msg.step)
    width_bytes = _pixel_bytes(msg.encoding) * int(msg.width)
    if len(msg.data) < height * max(step, width_bytes) or step < width_bytes:
        raise ValueError(
            f"{len(msg.data)} data bytes for {height} rows of {width_bytes} bytes (step {step})"
        )
    if step == width_bytes:
        return msg
    rows = np.asarray(msg.data)[: height * step].reshape(height, step)[:, :width_bytes]
    return dataclasses.replace(msg, data=np.ascontiguousarray(rows).reshape(-1))


def _pixel_bytes(encoding: str) -> int:
    from rosbags.image.image import to_cvtype

    depth, _, _, nchan = to_cvtype(encoding)
    return depth // 8 * nchan


_HEAP_KEPT: list[bool] = []


def keep_large_buffers() -> None:
    """Let glibc serve the multi-megabyte image buffers from its heap, and keep them there.

    rosbags copies every message out of its chunk into a fresh `bytes` (a raw 1292x964 pair is
    7.5 MB). By default glibc maps each allocation above its mmap threshold afresh and unmaps
    it when freed, so every copy first faults its pages in: reading a raw bag costs ~3x the
    CPU of the copies themselves. Raising the mmap threshold to 32 MB and the trim threshold
    to 128 MB (`mallopt`) keeps freed buffers for the next message. Once per process; no-op
    where glibc is not the allocator.
    """
    if _HEAP_KEPT:
        return
    _HEAP_KEPT.append(True)
    try:
        import ctypes

        libc = ctypes.CDLL("libc.so.6")
        m_trim_threshold, m_mmap_threshold = -1, -3
        libc.mallopt(m_mmap_threshold, 32 << 20)
        libc.mallopt(m_trim_threshold, 128 << 20)
    except (OSError, AttributeError):  # not glibc (macOS, musl, Windows)
        pass


@contextmanager
def open_bag(path: str | Path) -> Iterator[AnyReader]:
    """An open AnyReader on a ROS 1 .bag file or a ROS 2 bag folder; errors as BagFormatError."""
    reader = open_reader(path)
    try:
        yield reader
    finally:
        reader.close()


def open_reader(path: str | Path) -> AnyReader:
    """An opened AnyReader (the caller closes it); errors as BagFormatError (`open_bag`)."""
    path = Path(path)
    if path.is_file() and path.stat().st_size == 0:
        raise BagFormatError(
            f"{path}: the bag is an empty file (0 bytes): nothing was recorded into it (the "
            "recorder was stopped before it wrote the bag header); record again, or leave it out"
        )
    why = why_not_a_bag(path)
    if why is not None:
        raise BagFormatError(why)
    try:
        reader = AnyReader([path])
        reader.open()
    except Exception as err:  # rosbags raises several types (reader, storage, sqlite, mcap)
        raise BagFormatError(
            f"{path}: cannot open the bag ({type(err).__name__}: {err}); if the recording was "
            f"cut short, {repair_hint(path)}"
        ) from err
    return reader


def camera_info_fields(msg: Any) -> dict[str, Any]:
    """K (3, 3), D (n,), R (3, 3), P (3, 4), size and model of a CameraInfo (ROS 1 or ROS 2)."""

    def get(name: str) -> np.ndarray:  # a copy: not a view keeping the message's chunk alive
        return np.array(getattr(msg, name if hasattr(msg, name) else name.lower()), float)

    return {
        "width": int(msg.width),
        "height": int(msg.height),
        "distortion_model": str(msg.distortion_model or "plumb_bob"),
        "K": get("K").reshape(3, 3),
        "D": get("D").reshape(-1),
        "R": get("R").reshape(3, 3),
        "P": get("P").reshape(3, 4),
        "frame_id": str(msg.header.frame_id),
    }
