"""A line's plane and normal covariance in one compiled call (pose.line_plane).

Expectation: the two numpy-level functions it replaces, `cylinder.plane_from_line` (with the
right camera's pose) and `plane_noise.line_plane_cov`, to the last bit.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from pipevision.errors import DegenerateGeometry
from pipevision.vision.edges.types import Line2D
from pipevision.vision.pose.cylinder import plane_from_line
from pipevision.vision.pose.line_plane import CameraPlanes, line_plane
from pipevision.vision.pose.plane_noise import line_plane_cov, noise_params


def _line(rng: np.random.Generator, with_points: bool) -> Line2D:
    n = int(rng.integers(5, 60))
    m = rng.normal(size=2)
    m /= np.linalg.norm(m)
    x0 = rng.uniform(100, 900, 2)
    pts = x0 + np.outer(np.arange(n) * 3.0, [-m[1], m[0]]) + rng.normal(scale=0.4, size=(n, 1)) * m
    line = np.append(m, -m @ x0)
    ends = pts[[0, -1]] - (pts[[0, -1]] @ m + line[2])[:, None] * m
    return Line2D(line, ends, n, 0.4, 30.0, pts if with_points else None)


def test_line_plane_equals_plane_from_line_and_line_plane_cov():
    """Left (no pose) and right (a random rig pose) cameras, lines with and without their
    kept points, with and without the noise settings: equal to the last bit."""
    rng = np.random.default_rng(3)
    for trial in range(40):
        K = np.eye(3)
        K[0, 0], K[1, 1] = rng.uniform(300, 1500, 2)
        K[0, 2], K[1, 2] = rng.uniform(300, 700), rng.uniform(200, 500)
        T = None
        if trial % 2:
            T = np.eye(4)
            T[:3, :3] = Rotation.from_rotvec(rng.normal(scale=0.2, size=3)).as_matrix()
            T[:3, 3] = rng.normal(scale=0.1, size=3)
        ln = _line(rng, trial % 3 != 0)
        params = noise_params(corr_px=rng.uniform(1, 4), floor_px=0.02, bias_factor=1.1,
                              tilt_bias_factor=0.35, bias_scale_px=rng.uniform(0, 2))  # fmt: skip
        cam = CameraPlanes(K, T)
        plane, cov = line_plane(ln, cam, params)
        assert np.array_equal(plane, plane_from_line(ln.line, K, T)), trial
        R = None if T is None else T[:3, :3]
        assert cov is not None and np.array_equal(cov, line_plane_cov(ln, K, params, R)), trial
        plane2, none = line_plane(ln, cam)
        assert none is None and np.array_equal(plane2, plane)


def test_a_singular_k_is_a_degenerate_geometry():
    ln = _line(np.random.default_rng(0), True)
    with pytest.raises(DegenerateGeometry, match="K is singular"):
        line_plane(ln, CameraPlanes(np.zeros((3, 3))))
