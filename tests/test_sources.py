"""Frame sources: image folders, the renderer, and the source dispatch of `pipevision stream`."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from pipevision.errors import ImageError, PipevisionError
from pipevision.io.sources import ImageFolderSource
from pipevision.runs.stream_run import open_source
from pipevision.sim.render.render_source import RenderSource
from pipevision.vision.frame import StereoFrame
from pipevision.vision.frame_source import FrameSource


def _pairs(rng, n=3):
    return [
        (
            rng.integers(0, 255, (12, 16, 3), dtype=np.uint8),
            rng.integers(0, 255, (12, 16, 3), dtype=np.uint8),
        )
        for _ in range(n)
    ]


def test_folder_with_subfolders_and_stamps_in_names(tmp_path):
    pairs = _pairs(np.random.default_rng(0))
    (tmp_path / "left").mkdir()
    (tmp_path / "right").mkdir()
    stamps = [1_700_000_000_000_000_000 + 33_000_000 * i for i in range(3)]
    for (lft, rgt), t in zip(pairs, stamps, strict=True):
        cv2.imwrite(str(tmp_path / "left" / f"{t}.png"), lft)
        cv2.imwrite(str(tmp_path / "right" / f"{t}.png"), rgt)
    src = ImageFolderSource(tmp_path, gravity_cam=np.array([0, 1.0, 0]))
    assert isinstance(src, FrameSource) and len(src) == 3
    frames = list(src)
    assert [f.stamp_ns for f in frames] == stamps and [f.seq for f in frames] == [0, 1, 2]
    for f, (lft, rgt) in zip(frames, pairs, strict=True):
        np.testing.assert_array_equal(f.left, lft)
        np.testing.assert_array_equal(f.right, rgt)
        np.testing.assert_array_equal(f.gravity_cam, [0, 1, 0])


def test_flat_folder_without_stamps_uses_the_period(tmp_path):
    for i, (lft, rgt) in enumerate(_pairs(np.random.default_rng(1), 2)):
        cv2.imwrite(str(tmp_path / f"left_{i:03d}.png"), lft)
        cv2.imwrite(str(tmp_path / f"right_{i:03d}.png"), rgt)
    cv2.imwrite(str(tmp_path / "left_x.png"), np.zeros((12, 16, 3), np.uint8))
    cv2.imwrite(str(tmp_path / "right_x.png"), np.zeros((12, 16, 3), np.uint8))
    src = ImageFolderSource(tmp_path, period_ns=50)
    assert [f.stamp_ns for f in src] == [0, 50, 100]  # "left_x" has no number: all by period


def test_folder_errors(tmp_path):
    with pytest.raises(ImageError, match="not found"):
        ImageFolderSource(tmp_path / "none")
    cv2.imwrite(str(tmp_path / "left_0.png"), np.zeros((4, 4, 3), np.uint8))
    with pytest.raises(ImageError, match="found 1 left and 0 right"):
        ImageFolderSource(tmp_path)
    (tmp_path / "right_0.png").write_bytes(b"not a png")
    with pytest.raises(ImageError, match="not a readable image"):
        list(ImageFolderSource(tmp_path))


def test_render_source_is_deterministic_and_moves():
    a = RenderSource(n=3, seed=4)
    fa = list(a)
    fb = list(RenderSource(n=3, seed=4))
    assert all(np.array_equal(x.left, y.left) for x, y in zip(fa, fb, strict=True))
    assert fa[0].left.shape == (241, 323, 3) and fa[0].source == "render"
    t = [a.truths[f.stamp_ns].pipes[0].T_cam_pipe[:3, 3] for f in fa]
    assert 1e-3 < np.linalg.norm(t[1] - t[0]) < 0.1  # the vehicle sways by centimetres
    np.testing.assert_allclose(fa[0].gravity_cam, a.truths[fa[0].stamp_ns].gravity_cam)
    assert [f.stamp_ns - fa[0].stamp_ns for f in fa] == [0, 100_000_000, 200_000_000]


def test_stereo_frame_validates_its_images():
    img = np.zeros((4, 5, 3), np.uint8)
    with pytest.raises(ImageError, match=r"left: expected \(H, W, 3\) uint8 BGR, got float64"):
        StereoFrame(img.astype(float), img, 0)
    with pytest.raises(ImageError, match="left is"):
        StereoFrame(img, img[:3], 0)
    with pytest.raises(ImageError, match="q_arm"):
        StereoFrame(img, img, 0, q_arm=np.zeros(6))
    assert StereoFrame(img, img, np.int64(5)).stamp_ns == 5


def test_open_source_dispatch(tmp_path):
    with pytest.raises(PipevisionError, match="expected 'render', sim:ENDPOINT .*, a .bag file"):
        open_source(tmp_path / "missing")
    assert isinstance(open_source("render", n=1), RenderSource)
    (tmp_path / "left").mkdir()
    (tmp_path / "right").mkdir()
    for side in ("left", "right"):
        cv2.imwrite(str(tmp_path / side / "0.png"), np.zeros((4, 4, 3), np.uint8))
    assert isinstance(open_source(tmp_path), ImageFolderSource)


def test_render_source_keeps_only_recent_truths():
    from pipevision.sim.render.render_source import RenderSource

    src = RenderSource(n=5, scale=0.125, keep_truths=2)
    stamps = [f.stamp_ns for f in src]
    assert list(src.truths) == stamps[-2:]
