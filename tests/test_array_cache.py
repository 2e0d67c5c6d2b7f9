"""The disk cache of per-pixel rays (pipevision.array_cache): equal to computing them, robust to
a damaged file, a folder that cannot be written, another camera, and turned off."""

from __future__ import annotations

import numpy as np
import pytest

from pipevision import array_cache, camera
from pipevision.camera import CameraModel

K = np.array([[80.0, 0.0, 31.5], [0.0, 80.0, 23.5], [0.0, 0.0, 1.0]])
D = np.array([-0.28, 0.09, 1e-3, -5e-4, -0.012])


@pytest.fixture
def cache(tmp_path, monkeypatch):
    folder = tmp_path / "cache"
    monkeypatch.setenv("PIPEVISION_CACHE_DIR", str(folder))
    camera._pixel_rays.cache_clear()
    yield folder
    camera._pixel_rays.cache_clear()


def _rays_computed(cam: CameraModel) -> np.ndarray:
    u, v = np.meshgrid(np.arange(cam.width, dtype=float), np.arange(cam.height, dtype=float))
    rays = cam.unproject(np.column_stack([u.ravel(), v.ravel()]))
    return rays.reshape(cam.height, cam.width, 3).astype(np.float32)


def _fresh(cam: CameraModel) -> np.ndarray:
    camera._pixel_rays.cache_clear()  # the in-memory cache: the next call reads the disk
    return cam.pixel_rays()


def test_the_kept_rays_equal_the_computed_ones_bit_for_bit(cache):
    cam = CameraModel(64, 48, K, D)
    first = cam.pixel_rays()
    files = list(cache.glob("rays-*.npy"))
    assert len(files) == 1
    np.testing.assert_array_equal(first, _rays_computed(cam))
    again = _fresh(cam)
    np.testing.assert_array_equal(again, first)
    assert not again.flags.writeable
    other = CameraModel(64, 48, K, D * 0.5)  # another lens: another file, other rays
    assert not np.array_equal(_fresh(other), first)
    assert len(list(cache.glob("rays-*.npy"))) == 2


@pytest.mark.parametrize(
    "damage",
    [b"", b"not an npy file", b"\x93NUMPY\x01\x00v\x00{'descr'"],
    ids=["empty", "garbage", "truncated"],
)
def test_a_damaged_file_is_computed_again_and_replaced(cache, damage):
    cam = CameraModel(64, 48, K, D)
    expected = cam.pixel_rays()
    (path,) = cache.glob("rays-*.npy")
    path.write_bytes(damage)
    np.testing.assert_array_equal(_fresh(cam), expected)
    np.testing.assert_array_equal(np.load(path), expected)


def test_a_file_of_another_shape_is_not_used(cache):
    cam = CameraModel(64, 48, K, D)
    cam.pixel_rays()
    (path,) = cache.glob("rays-*.npy")
    np.save(path, np.zeros((2, 2, 3), np.float32))
    np.testing.assert_array_equal(_fresh(cam), _rays_computed(cam))


def test_an_unwritable_folder_costs_only_the_time(tmp_path, monkeypatch):
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    monkeypatch.setenv("PIPEVISION_CACHE_DIR", str(blocker / "below"))
    cam = CameraModel(64, 48, K, D)
    np.testing.assert_array_equal(_fresh(cam), _rays_computed(cam))
    camera._pixel_rays.cache_clear()


def test_off_keeps_nothing_and_the_default_is_the_user_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("PIPEVISION_CACHE_DIR", "off")
    assert array_cache.cache_dir() is None
    calls = []
    out = array_cache.load_or_compute(
        "x", b"k", [array_cache.__file__], lambda: calls.append(1) or np.ones(3), (3,), float
    )
    assert calls == [1] and out.tolist() == [1.0, 1.0, 1.0]
    monkeypatch.delenv("PIPEVISION_CACHE_DIR")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert array_cache.cache_dir() == tmp_path / "xdg" / "pipevision"
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert array_cache.cache_dir() == tmp_path / "home" / ".cache" / "pipevision"


def test_an_edit_of_the_computing_code_names_another_file(cache, tmp_path):
    src = tmp_path / "code.py"
    src.write_text("a = 1\n")
    make = lambda: np.arange(4.0)  # noqa: E731
    array_cache.load_or_compute("t", b"k", [src], make, (4,), float)
    src.write_text("a = 2\n")
    array_cache._source_hash.cache_clear()
    array_cache.load_or_compute("t", b"k", [src], make, (4,), float)
    assert len(list(cache.glob("t-*.npy"))) == 2
