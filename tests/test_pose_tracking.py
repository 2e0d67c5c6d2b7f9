"""Pose trackers: convergence, odometry prediction, gates, life counters, sign of the axis."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from pipevision.transforms import check_T, invert_T, make_T
from pipevision.vision.pose.cylinder import fit_axis, tangent_planes
from pipevision.vision.pose.pose_tracking import (
    EndPoseTracker,
    GraspPoseTracker,
    TrackerConfig,
    camera_motion,
)

P_END = np.array([0.2, 0.1, 2.0])
U_PIPE = np.array([0.6, 0.0, 0.8])
SIG_P, SIG_A = 0.01, 0.005  # measurement noise [m], [rad]
COV = np.diag([SIG_P**2] * 3 + [SIG_A**2] * 3)


def _measure(p, u, rng, sig_p=SIG_P, sig_a=SIG_A):
    v = rng.normal(scale=sig_a, size=3)
    u_m = u + v - (v @ u) * u
    return p + rng.normal(scale=sig_p, size=3), u_m / np.linalg.norm(u_m), COV


def _angle(a, b):
    return float(np.arctan2(np.linalg.norm(np.cross(a, b)), abs(a @ b)))


def _within(state, p, u, n_sigma=3.5):
    """The state's errors are within n_sigma of its own covariance, which beats one measurement."""
    sig_p, sig_u = np.sqrt(np.trace(state.cov[:3, :3])), np.sqrt(np.trace(state.cov[3:, 3:]))
    assert sig_p < SIG_P * np.sqrt(3) and sig_u < SIG_A * np.sqrt(2)
    assert np.linalg.norm(state.position - p) < n_sigma * sig_p
    assert _angle(state.direction, u) < n_sigma * sig_u


def test_valid_after_two_hits_and_converges_on_a_static_target():
    rng = np.random.default_rng(0)
    tr = EndPoseTracker()
    s = tr.step(end=_measure(P_END, U_PIPE, rng))
    assert s.event == "init" and not s.valid and s.hits == 1
    s = tr.step(end=_measure(P_END, U_PIPE, rng))
    assert s.event == "update" and s.valid and s.hits == 2
    errs = []
    for _ in range(60):
        s = tr.step(end=_measure(P_END, U_PIPE, rng), dt_s=0.1)
        errs.append(np.linalg.norm(s.position - P_END))
    assert np.median(errs[-20:]) < 0.5 * SIG_P * np.sqrt(3)  # better than one measurement
    _within(s, P_END, U_PIPE)


def test_follows_a_static_target_while_the_camera_moves_with_known_odometry():
    rng = np.random.default_rng(1)
    tr = EndPoseTracker()
    T_world_cam = np.eye(4)
    p_w, u_w = P_END.copy(), U_PIPE.copy()
    errs = []
    for k in range(60):
        step = make_T(
            Rotation.from_rotvec(rng.normal(scale=0.02, size=3)).as_matrix(),
            [0.02, 0.01 * np.sin(k / 5), 0.01],
        )  # the camera's motion since the previous frame (T_cam_prev_cam_now)
        T_world_cam = T_world_cam @ step
        T_cam_world = invert_T(T_world_cam)
        p, u = T_cam_world[:3, :3] @ p_w + T_cam_world[:3, 3], T_cam_world[:3, :3] @ u_w
        s = tr.step(step if k else None, end=_measure(p, u, rng))
        assert not s.event.startswith("rejected"), s.event
        errs.append(np.linalg.norm(s.position - p))
    assert s.valid and np.median(errs[-20:]) < SIG_P
    _within(s, p, u)


def test_camera_motion_from_vehicle_odometry():
    rng = np.random.default_rng(2)
    T_vehicle_cam = make_T(Rotation.random(random_state=3).as_matrix(), [1.0, -0.1, 0.4])
    T_w_v0 = make_T(Rotation.random(random_state=4).as_matrix(), rng.normal(size=3))
    T_v0_v1 = make_T(Rotation.from_rotvec([0.0, 0.1, 0.2]).as_matrix(), [0.3, 0.0, 0.1])
    T_c0_c1 = camera_motion(T_v0_v1, T_vehicle_cam)
    check_T(T_c0_c1)
    T_w_c0, T_w_c1 = T_w_v0 @ T_vehicle_cam, T_w_v0 @ T_v0_v1 @ T_vehicle_cam
    np.testing.assert_allclose(T_c0_c1, invert_T(T_w_c0) @ T_w_c1, atol=1e-12)


def test_gross_outliers_are_rejected_by_the_gates():
    rng = np.random.default_rng(5)
    tr = EndPoseTracker(TrackerConfig(max_misses=10))
    for _ in range(10):
        tr.step(end=_measure(P_END, U_PIPE, rng))
    before = tr.step()
    assert before.event == "miss" and before.misses == 1 and before.valid
    outliers = [
        ((P_END + [0.8, 0, 0], U_PIPE, COV), "position jump"),
        ((P_END + [0.08, 0, 0], U_PIPE, COV), "Mahalanobis"),  # 8 cm at 1 cm sigma
        ((P_END, np.array([0.0, 1.0, 0.0]), COV), "angle"),
        ((P_END * 3, U_PIPE, COV), "range"),
    ]
    for meas, why in outliers:
        s = tr.step(end=meas)
        assert s.event.startswith("rejected") and why in s.event, s.event
        np.testing.assert_allclose(s.position, before.position, atol=1e-12)
    assert s.misses == 5 and s.valid  # rejections count as misses; no reset before 10


def test_reset_after_misses_and_restart():
    rng = np.random.default_rng(6)
    cfg = TrackerConfig(max_misses=3)
    tr = EndPoseTracker(cfg)
    for _ in range(3):
        tr.step(end=_measure(P_END, U_PIPE, rng))
    assert tr.step().misses == 1 and tr.step().misses == 2
    s = tr.step()
    assert "reset" in s.event and s.position is None and not s.valid and s.hits == 0
    assert tr.T_cam_end([0, 1, 0]) is None
    s = tr.step(end=_measure(P_END, U_PIPE, rng))
    assert s.event == "init" and s.hits == 1 and not s.valid


def test_a_tentative_track_is_replaced_by_a_measurement_it_fails():
    rng = np.random.default_rng(7)
    tr = EndPoseTracker()
    tr.step(end=_measure(P_END + [1.0, 0, 0], U_PIPE, rng))  # a false first detection
    s = tr.step(end=_measure(P_END, U_PIPE, rng))
    assert s.event.startswith("init (tentative") and s.hits == 1
    s = tr.step(end=_measure(P_END, U_PIPE, rng))
    assert s.valid and np.linalg.norm(s.position - P_END) < 3 * SIG_P


def test_direction_sign_flips_are_absorbed():
    rng = np.random.default_rng(8)
    tr = EndPoseTracker()
    first = None
    for k in range(30):
        p, u, cov = _measure(P_END, U_PIPE, rng)
        s = tr.step(end=(p, u if k % 3 else -u, cov))
        assert not s.event.startswith("rejected"), s.event
        first = s.direction if first is None else first
        assert s.direction @ first > 0.99
    _within(s, P_END, U_PIPE)


def _axis_seen(p_line, u, sigma=1e-3):
    c_r = np.array([0.28, 0.0, 0.0])
    planes = np.vstack([tangent_planes(p_line, u, 0.05, c) for c in (np.zeros(3), c_r)])
    centres = np.array([np.zeros(3), np.zeros(3), c_r, c_r])
    return fit_axis(planes, 0.05, centres=centres, sigma_rad=sigma)


def test_axis_only_updates_move_only_the_components_across_the_axis():
    rng = np.random.default_rng(9)
    tr = EndPoseTracker(TrackerConfig(max_misses=3))
    for _ in range(5):
        s0 = tr.step(end=_measure(P_END, U_PIPE, rng))
    along0 = s0.position @ U_PIPE
    # The pipe seen 2 cm to the side of the tracked end, end not in view, for many frames.
    offset = np.array([0.0, 0.02, 0.0])
    axis = _axis_seen(P_END + offset + 0.4 * U_PIPE, U_PIPE)
    for _ in range(20):
        s = tr.step(axis=axis)
        assert s.event == "axis" and s.misses == 0 and s.hits == s0.hits
    assert s.valid
    across = s.position - P_END - (s.position - P_END) @ U_PIPE * U_PIPE
    np.testing.assert_allclose(across, offset, atol=3e-3)  # moved onto the seen axis
    assert abs(s.position @ U_PIPE - along0) < 2e-3  # along the axis: unobserved, unchanged
    # A far-off axis is gated; without an accepted update the misses count again.
    s = tr.step(axis=_axis_seen(P_END + [0, 0.5, 0], U_PIPE))
    assert s.event.startswith("rejected") and s.misses == 1


def test_axis_only_without_a_track_is_not_an_initialisation():
    s = EndPoseTracker().step(axis=_axis_seen(P_END, U_PIPE))
    assert s.position is None and "no track" in s.event


def test_grasp_tracker_holds_the_grasp_pose_in_the_vehicle_while_it_moves():
    rng = np.random.default_rng(10)
    T_vehicle_cam = make_T(Rotation.from_rotvec([0, 0.6, 0]).as_matrix(), [1.0, -0.1, 0.4])
    T_pipe_grasp = make_T(Rotation.from_rotvec([0, 0, 0.3]).as_matrix(), [0.0, 0.0, -0.05])
    tr = GraspPoseTracker(T_vehicle_cam, T_pipe_grasp)
    g_w = np.array([0.0, 0.0, 1.0])
    T_w_v = np.eye(4)
    p_w, u_w = np.array([2.5, 0.2, 1.0]), np.array([0.0, 1.0, 0.0])
    for k in range(40):
        step = make_T(Rotation.from_rotvec([0, 0, 0.01]).as_matrix(), [0.02, 0.0, 0.005])
        T_w_v = T_w_v @ step
        T_cam_w = invert_T(T_w_v @ T_vehicle_cam)
        p_c, u_c = T_cam_w[:3, :3] @ p_w + T_cam_w[:3, 3], T_cam_w[:3, :3] @ u_w
        s = tr.step(step if k else None, grasp=_measure(p_c, u_c, rng))
        assert not s.event.startswith("rejected"), s.event
    T_v_w = invert_T(T_w_v)
    p_v = T_v_w[:3, :3] @ p_w + T_v_w[:3, 3]
    assert s.valid
    _within(s, p_v, T_v_w[:3, :3] @ u_w)
    g_v = T_v_w[:3, :3] @ g_w
    T = tr.T_vehicle_grasp(g_v)
    check_T(T, tol=1e-9)
    R_pipe = T[:3, :3] @ T_pipe_grasp[:3, :3].T
    np.testing.assert_allclose(R_pipe[:, 0], s.direction, atol=1e-12)
    g_perp = g_v - (g_v @ R_pipe[:, 0]) * R_pipe[:, 0]
    np.testing.assert_allclose(R_pipe[:, 2], g_perp / np.linalg.norm(g_perp), atol=1e-12)
    # The vehicle frame axis-only update works too.
    T_cam_v = invert_T(T_vehicle_cam)
    axis = _axis_seen(
        T_cam_v[:3, :3] @ p_v + T_cam_v[:3, 3], T_cam_v[:3, :3] @ (T_v_w[:3, :3] @ u_w)
    )
    assert tr.step(axis=axis).event == "axis"


def test_trackers_check_their_transforms():
    with pytest.raises(ValueError, match="T_cam_prev_cam_now"):
        EndPoseTracker().step(np.zeros((4, 4)))
    with pytest.raises(ValueError, match="T_vehicle_cam"):
        GraspPoseTracker(np.ones((3, 3)))
