"""Rotation helpers of pipevision.transforms against scipy's."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from pipevision.transforms import R_from_rpy, quat_xyzw, rot_x, rot_y, rot_z, wrap_pi


def test_quat_xyzw_is_scipys_canonical_quaternion():
    """Seeded random rotations, the identity and half turns about each axis and about a
    diagonal (where the trace branch fails and the largest diagonal element decides)."""
    rng = np.random.default_rng(7)
    Rs = list(Rotation.random(500, random_state=rng).as_matrix())
    Rs += [np.eye(3), rot_x(np.pi), rot_y(np.pi), rot_z(np.pi), rot_x(np.pi - 1e-9)]
    Rs.append(Rotation.from_rotvec(np.pi * np.array([1.0, 1.0, 1.0]) / np.sqrt(3)).as_matrix())
    for R in Rs:
        q = quat_xyzw(R)
        ref = Rotation.from_matrix(R).as_quat(canonical=True)
        assert abs(np.linalg.norm(q) - 1.0) < 1e-12 and q[3] >= 0
        if abs(q[3]) < 1e-9:  # a half turn: q and -q are both canonical up to w = 0
            q = q * np.sign(q @ ref)
        np.testing.assert_allclose(q, ref, atol=1e-12)
        np.testing.assert_allclose(Rotation.from_quat(q).as_matrix(), R, atol=1e-12)


def test_R_from_rpy_is_scipys_fixed_axis_xyz():
    """The grasp's roll-pitch-yaw (PipeFrameConfig) without scipy: Rz(yaw) Ry(pitch) Rx(roll)."""
    rng = np.random.default_rng(3)
    for rpy in [*rng.uniform(-4.0, 4.0, (300, 3)), (0.0, 0.0, 0.0), (0.0, np.pi / 2, 0.0)]:
        ref = Rotation.from_euler("xyz", rpy).as_matrix()
        np.testing.assert_allclose(R_from_rpy(rpy), ref, atol=1e-14)
    r, p, y = 0.3, -1.1, 2.5
    np.testing.assert_allclose(R_from_rpy((r, p, y)), rot_z(y) @ rot_y(p) @ rot_x(r), atol=1e-14)


def test_wrap_pi_is_closed_at_plus_pi_and_open_at_minus_pi():
    # the boundaries, whole turns away from them, and the float on either side of +-pi
    assert wrap_pi(np.pi) == np.pi and wrap_pi(-np.pi) == np.pi
    assert wrap_pi(3.0 * np.pi) == np.pi and wrap_pi(-3.0 * np.pi) == np.pi
    assert wrap_pi(0.0) == 0.0 and wrap_pi(2.0 * np.pi) == 0.0
    assert wrap_pi(np.nextafter(-np.pi, 0.0)) > -np.pi
    assert abs(wrap_pi(np.pi + 0.1) - (-np.pi + 0.1)) < 1e-12
    assert abs(wrap_pi(-np.pi - 0.1) - (np.pi - 0.1)) < 1e-12
    # many turns, both signs, arrays: always in (-pi, pi] and a whole number of turns away
    a = np.random.default_rng(0).uniform(-50.0, 50.0, 1000)
    w = np.asarray(wrap_pi(a))
    assert w.shape == a.shape and np.all(w > -np.pi) and np.all(w <= np.pi)
    turns = (a - w) / (2.0 * np.pi)
    assert np.allclose(turns, np.round(turns), atol=1e-9)
