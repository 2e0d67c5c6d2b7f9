"""Image files into BGR: colour required, 16-bit by real bit depth, truncated files refused."""

from __future__ import annotations

import warnings

import cv2
import numpy as np
import pytest

from pipevision.errors import ImageError, UsageError
from pipevision.io.images import BitDepthWarning, guess_bit_depth, read_bgr


def _colour(seed: int = 0, h: int = 48, w: int = 64) -> np.ndarray:
    """A smooth colour image (compresses like a photo; JPEG keeps it close)."""
    rng = np.random.default_rng(seed)
    v, u = np.mgrid[0:h, 0:w]
    base = rng.uniform(40, 200, 3)
    img = base + 40 * np.sin(u[..., None] / 7.0 + np.arange(3)) * np.cos(v[..., None] / 9.0)
    return np.clip(img, 0, 255).astype(np.uint8)


@pytest.mark.parametrize("ext", [".png", ".jpg", ".bmp", ".tif"])
def test_colour_files_round_trip(tmp_path, ext):
    img = _colour(1)
    path = tmp_path / f"a{ext}"
    assert cv2.imwrite(str(path), img)
    got = read_bgr(path)
    assert got.shape == img.shape and got.dtype == np.uint8
    tol = 12 if ext == ".jpg" else 0
    assert np.abs(got.astype(int) - img).max() <= tol


def test_alpha_is_dropped(tmp_path):
    img = _colour(2)
    bgra = np.dstack([img, np.full(img.shape[:2], 77, np.uint8)])
    cv2.imwrite(str(tmp_path / "a.png"), bgra)
    np.testing.assert_array_equal(read_bgr(tmp_path / "a.png"), img)


@pytest.mark.parametrize("ext", [".png", ".jpg"])
def test_grey_one_channel_image_is_refused(tmp_path, ext):
    path = tmp_path / f"grey{ext}"
    cv2.imwrite(str(path), cv2.cvtColor(_colour(3), cv2.COLOR_BGR2GRAY))
    with pytest.raises(ImageError, match="grey") as err:
        read_bgr(path)
    msg = str(err.value)
    assert str(path) in msg and "colour BGR" in msg and "HSV ROI" in msg


def test_grey_stored_as_three_equal_channels_is_refused(tmp_path):
    grey = cv2.cvtColor(_colour(4), cv2.COLOR_BGR2GRAY)
    cv2.imwrite(str(tmp_path / "g.png"), cv2.merge([grey, grey, grey]))
    with pytest.raises(ImageError, match="three equal channels"):
        read_bgr(tmp_path / "g.png")


def test_uniform_image_is_a_valid_empty_view(tmp_path):
    cv2.imwrite(str(tmp_path / "black.png"), np.zeros((8, 8, 3), np.uint8))
    assert read_bgr(tmp_path / "black.png").max() == 0


def test_12_bit_data_in_16_bit_png_scaled_by_the_given_depth(tmp_path):
    rng = np.random.default_rng(5)
    img12 = rng.integers(0, 4096, (30, 40, 3)).astype(np.uint16)
    img12[0, 0] = [4095, 0, 2048]
    cv2.imwrite(str(tmp_path / "a.png"), img12)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a stated depth gives no warning
        got = read_bgr(tmp_path / "a.png", bit_depth=12)
    expected = np.rint(img12 * (255.0 / 4095.0)).astype(np.uint8)  # independent of the code
    assert np.abs(got.astype(int) - expected).max() <= 1
    assert got[0, 0].tolist() == [255, 0, 128]
    assert got.mean() == pytest.approx(127.5, abs=3)  # not "nearly black" (16-bit: 8)


def test_guessed_bit_depth_warns_with_file_and_depth(tmp_path):
    img12 = np.random.default_rng(6).integers(0, 4096, (30, 40, 3)).astype(np.uint16)
    img12[5, 5, 1] = 4000
    path = tmp_path / "cam12.png"
    cv2.imwrite(str(path), img12)
    with pytest.warns(BitDepthWarning) as rec:
        got = read_bgr(path)
    msg = str(rec[0].message)
    assert str(path) in msg and "12-bit" in msg and "--bit-depth" in msg
    np.testing.assert_array_equal(got, read_bgr(path, bit_depth=12))


def test_full_16_bit_and_8_bit_depths(tmp_path):
    img = np.array([[[0, 65535, 32768]]], np.uint16).repeat(4, 0)
    cv2.imwrite(str(tmp_path / "a.png"), img)
    assert read_bgr(tmp_path / "a.png", bit_depth=16)[0, 0].tolist() == [0, 255, 128]
    with pytest.warns(BitDepthWarning, match="16-bit data"):
        read_bgr(tmp_path / "a.png")


def test_values_above_the_given_depth_are_an_error(tmp_path):
    img = np.full((4, 4, 3), 1000, np.uint16)
    img[0, 0, 0] = 5000
    cv2.imwrite(str(tmp_path / "a.png"), img)
    with pytest.raises(ImageError, match="up to 5000, above 4095") as err:
        read_bgr(tmp_path / "a.png", bit_depth=12)
    assert "--bit-depth" in str(err.value) and "e.g. 14" in str(err.value)


@pytest.mark.parametrize("depth", [0, 17, -1, 12.0, True])
def test_bad_bit_depth_is_a_usage_error(tmp_path, depth):
    cv2.imwrite(str(tmp_path / "a.png"), _colour())
    with pytest.raises(UsageError, match="--bit-depth"):
        read_bgr(tmp_path / "a.png", bit_depth=depth)


def test_guess_bit_depth():
    assert [guess_bit_depth(m) for m in (0, 255, 256, 1023, 1024, 4095, 16383, 65535)] == [
        8, 8, 10, 10, 12, 12, 14, 16,
    ]  # fmt: skip


@pytest.mark.parametrize(
    "ext, keep", [(".jpg", 0.6), (".jpg", 0.98), (".png", 0.5), (".png", 0.99)]
)
def test_truncated_file_is_an_error_naming_it(tmp_path, ext, keep):
    src = tmp_path / f"full{ext}"
    cv2.imwrite(str(src), _colour(7, 120, 160))
    data = src.read_bytes()
    cut = tmp_path / f"cut{ext}"
    cut.write_bytes(data[: int(len(data) * keep)])
    # OpenCV itself returns an image for some of these cuts (grey-filled for JPEG)
    with pytest.raises(ImageError, match="truncated") as err:
        read_bgr(cut)
    assert str(cut) in str(err.value)


def test_jpeg_with_trailing_bytes_after_the_end_marker_is_read(tmp_path):
    src = tmp_path / "a.jpg"
    cv2.imwrite(str(src), _colour(8))
    src.write_bytes(src.read_bytes() + b"\x00" * 16)  # some cameras pad files
    assert read_bgr(src).shape == (48, 64, 3)


def test_missing_and_garbage_files(tmp_path):
    with pytest.raises(ImageError, match="no such image file"):
        read_bgr(tmp_path / "none.png")
    (tmp_path / "x.png").write_bytes(b"not a png")
    with pytest.raises(ImageError, match="not a readable image"):
        read_bgr(tmp_path / "x.png")
    (tmp_path / "empty.jpg").write_bytes(b"")
    with pytest.raises(ImageError, match="empty.jpg"):
        read_bgr(tmp_path / "empty.jpg")


def test_float_images_are_refused(tmp_path):
    path = tmp_path / "f.tif"
    cv2.imwrite(str(path), np.random.default_rng(9).random((8, 8, 3)).astype(np.float32))
    with pytest.raises(ImageError, match="float32 samples"):
        read_bgr(path)


def test_image_folder_source_reads_through_read_bgr(tmp_path):
    from pipevision.io.sources import ImageFolderSource

    img12 = np.random.default_rng(10).integers(0, 4096, (12, 16, 3)).astype(np.uint16)
    cv2.imwrite(str(tmp_path / "left_0.png"), img12)
    cv2.imwrite(str(tmp_path / "right_0.png"), img12[::-1].copy())
    (frame,) = list(ImageFolderSource(tmp_path, bit_depth=12))
    np.testing.assert_array_equal(frame.left, read_bgr(tmp_path / "left_0.png", bit_depth=12))
    grey = cv2.cvtColor(_colour(11, 12, 16), cv2.COLOR_BGR2GRAY)
    cv2.imwrite(str(tmp_path / "right_0.png"), grey)
    with pytest.raises(ImageError, match="right_0.png: is a grey"):
        list(ImageFolderSource(tmp_path, bit_depth=12))
