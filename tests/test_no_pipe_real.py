"""Real underwater images without a pipe: the detector must find none (issue 25 part 5).

The 23 images (`../shared/data/underwater_no_pipe`, SOURCE.md there: FUnIE-GAN's EUVP samples,
MIT) are not part of ../shared's data: a developer brings them from the FUnIE-GAN repository
(data/test/A), and the test is skipped where they are absent, CI included.
They are single 256x256 photographs of reefs, sand, rays, turtles and divers. Each is made a
stereo pair for the 0.25-scaled simulated rig (323x241): resized to (323 + d) x 241 and cut
into a left image (the first 323 columns) and a right one (the last 323), so that every pixel
has the disparity d = fx B / 3 m of a fronto-parallel scene 3 m away. The default pipeline runs
on each; no pair may give a pipe.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from conftest import SHARED_DATA, require_extra

from pipevision.vision.frame import StereoFrame
from pipevision.vision.pipeline import Pipeline

RANGE_M = 3.0  # distance of the plane the shift stands for [m]


def stereo_pair(bgr: np.ndarray, rig) -> tuple[np.ndarray, np.ndarray, int]:
    """(left, right, d [px]) of one image seen as a plane RANGE_M in front of the rig."""
    w, h = rig.left.width, rig.left.height
    d = int(round(rig.left.fx * abs(rig.T_left_right[0, 3]) / RANGE_M))
    wide = cv2.resize(bgr, (w + d, h), interpolation=cv2.INTER_AREA)
    return np.ascontiguousarray(wide[:, :w]), np.ascontiguousarray(wide[:, d:]), d


FOLDER = SHARED_DATA / "underwater_no_pipe"
NAMES = [f"funie_A_{i:02d}.jpg" for i in range(1, 24)]
# Found by the colour ROI of today's detector (its hue band takes a reef's orange corals and a
# turtle's shell on yellow sand); the colour-free detector of issue 25 is to clear them.
KNOWN_FALSE = {"funie_A_18.jpg", "funie_A_20.jpg"}


@pytest.fixture(scope="module")
def pipeline(small_rig):
    folder = require_extra(FOLDER, "github:xahidbuffon/FUnIE-GAN data/test/A")
    assert (folder / "SOURCE.md").exists() and len(list(folder.glob("*.jpg"))) == len(NAMES)
    return Pipeline(small_rig, robot=False)


@pytest.mark.parametrize(
    "name",
    [
        pytest.param(n, marks=pytest.mark.xfail(reason="today's colour ROI finds a pipe here"))
        if n in KNOWN_FALSE
        else n
        for n in NAMES
    ],
)
def test_no_pipe_in_a_real_underwater_image(name, pipeline, small_rig):
    bgr = cv2.imread(str(FOLDER / name))
    assert bgr is not None and bgr.shape[1] <= 640, name
    left, right, d = stereo_pair(bgr, small_rig)
    assert 20 <= d <= 40  # px
    det = pipeline.process(StereoFrame(left, right, 0, source=name))
    assert not det.detected, f"a pipe found in {name} (stage {det.failed_stage})"
