"""Unit tests of the mission: supervisor, capture geometry, goal pose, perception, campaign."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import make_scene

from pipevision.errors import ConfigError
from pipevision.mission.capture import GripperGeometry
from pipevision.mission.conditions import MISSION_CONDITIONS, mission_condition
from pipevision.mission.loop import grasp_error
from pipevision.mission.perception import (
    TruthPerception,
    measurement_from_json,
    nominal_cov,
)
from pipevision.mission.supervisor import MissionSupervisor, Observation
from pipevision.mission.target import GraspTarget, grasp_measurement, grasp_pose
from pipevision.mission.trial import TrialConfig, TrialResult
from pipevision.runs.campaign_table import summary_table, wilson, write_csv
from pipevision.transforms import make_T, rot_x, rot_z


@pytest.fixture(scope="module")
def fingers(robot):
    return GripperGeometry(robot)


def obs(t, valid=True, err=1.0, ang=1.0, cur=0.2, motor=0.0, risen=0.0, floor=False, q=None):
    q = np.zeros(7) if q is None else q
    return Observation(t, valid, err, ang, cur, motor, q, risen, floor)


def test_supervisor_runs_the_mission_phases_in_order():
    cfg = TrialConfig(settle_s=1.0)
    sup = MissionSupervisor(cfg)
    sup.step(obs(0.0, valid=False))
    assert sup.phase == "survey" and sup.action == "survey"
    sup.step(obs(2.0))
    assert sup.phase == "approach" and sup.action == "grasp" and sup.t_detected == 2.0
    sup.step(obs(3.0, err=0.01, ang=0.05))
    sup.step(obs(3.5, err=0.01, ang=0.05))
    assert sup.phase == "approach"  # not settled for settle_s yet
    sup.step(obs(4.0, err=0.01, ang=0.05))
    assert sup.phase == "closing" and sup.gripper_command == 1
    sup.step(obs(4.5, cur=1.3, motor=0.3))
    sup.step(obs(4.7, cur=1.4, motor=0.31))
    assert sup.phase == "lift" and sup.gripper_command == 0 and sup.t_grasped == 4.7
    sup.step(obs(6.0, risen=cfg.lift_m))
    assert sup.phase == "transport"
    q_t = np.array(sup.sup.q_transport)
    sup.step(obs(8.0, q=q_t + 0.05))
    assert sup.done and sup.success and sup.reason == ""


def test_supervisor_sequential_station_phase_and_end_at_grasp():
    cfg = TrialConfig(settle_s=1.0, scheme="sequential", end_at_grasp=True)
    sup = MissionSupervisor(cfg)
    sup.step(obs(0.0))
    assert sup.phase == "station" and sup.action == "station"

    def st(t, d, yaw=0.01, **kw):
        o = obs(t, **kw)
        return Observation(*[getattr(o, f) for f in o.__dataclass_fields__][:9], d, yaw)

    sup.step(st(1.0, 0.03))
    sup.step(st(1.5, 0.08))  # off the station again: the clock restarts
    sup.step(st(2.0, 0.03))
    sup.step(st(2.9, 0.03, yaw=0.02))
    assert sup.phase == "station"
    sup.step(st(3.0, 0.03))
    assert sup.phase == "approach" and sup.t_station == 3.0 and sup.action == "grasp"
    sup.step(obs(3.5, err=0.01, ang=0.05))
    sup.step(obs(4.5, err=0.01, ang=0.05))
    assert sup.phase == "closing"
    sup.step(obs(5.0, cur=1.3, motor=0.3))
    sup.step(obs(5.2, cur=1.4, motor=0.31))
    assert sup.done and sup.success and sup.t_end == 5.2 == sup.t_grasped  # no lift


def test_supervisor_settling_restarts_when_the_error_grows():
    sup = MissionSupervisor(TrialConfig(settle_s=1.0))
    sup.step(obs(0.0))
    for t, e in ((1.0, 0.01), (1.6, 0.05), (2.0, 0.01), (2.9, 0.01)):
        sup.step(obs(t, err=e, ang=0.0))
    assert sup.phase == "approach"
    sup.step(obs(3.0, err=0.01, ang=0.0))
    assert sup.phase == "closing"


@pytest.mark.parametrize(
    ("steps", "reason"),
    [
        ([obs(61.0, valid=False)], "not_detected"),
        ([obs(0.0), obs(61.0)], "grasp_timeout"),
        ([obs(0.0), obs(5.0, valid=False), obs(13.1, valid=False)], "target_lost"),
        ([obs(0.0), obs(1.0, floor=True)], "floor_contact"),
        (
            [obs(0.0), obs(1, err=0, ang=0), obs(2.5, err=0, ang=0), obs(3, motor=1.16)],
            "empty_grasp",
        ),
    ],
)
def test_supervisor_aborts_safely_with_the_reason(steps, reason):
    cfg = TrialConfig()
    sup = MissionSupervisor(cfg)
    for o in steps:
        sup.step(o)
    assert sup.phase == "abort" and sup.reason == reason
    assert sup.gripper_command == -1 and sup.action == "lift"
    t = steps[-1].t_s
    sup.step(obs(t + cfg.abort_s + 0.1, valid=False))
    assert sup.done and not sup.success


def test_capture_needs_the_pipe_between_the_fingers(fingers):
    centred = fingers.capture(make_T(rot_z(np.pi / 2), [0, 0.1, 0.01]), 0.05, 1.0)
    assert centred.caught and 0.0 < centred.contact_angle_rad < 1.2
    deeper = fingers.capture(make_T(rot_z(np.pi / 2), [0, 0.1, 0.03]), 0.05, 1.0)
    assert deeper.contact_angle_rad > centred.contact_angle_rad  # fingers wrap further
    for T, why in (
        (make_T(rot_z(np.pi / 2), [0.06, 0.0, 0.01]), "across the fingers"),
        (make_T(rot_z(np.pi / 2), [0.0, 0.0, 0.09]), "along the approach"),
        (make_T(np.eye(3), [0.0, 0.0, 0.01]), "deg"),  # axis along x: across the closing
        (make_T(rot_z(np.pi / 2), [0.0, 0.45, 0.01]), "off the pipe's end"),
    ):
        c = fingers.capture(T, 0.05, 1.0)
        assert not c.caught and c.contact_angle_rad is None and why in c.reason


def test_grasp_pose_is_a_frame_on_the_axis_with_the_approach_down():
    rng = np.random.default_rng(0)
    for _ in range(10):
        axis = np.array([*rng.normal(size=2), 0.1 * rng.normal()])
        p = rng.normal(size=3)
        T_wv = make_T(np.eye(3), p + np.array([*rng.normal(size=2), -1.2]))
        R_ee = rot_z(rng.uniform(-np.pi, np.pi))
        for tilt in (0.0, 0.26):
            T = grasp_pose(p, axis, T_wv, R_ee, tilt)
            R = T[:3, :3]
            assert np.allclose(R.T @ R, np.eye(3), atol=1e-12) and np.linalg.det(R) > 0
            assert abs(abs(R[:, 1] @ axis) / np.linalg.norm(axis) - 1) < 1e-12
            assert R[:, 1] @ R_ee[:, 1] >= 0  # the short way round
            u = axis / np.linalg.norm(axis)
            gz = np.array([0.0, 0.0, 1.0]) - u[2] * u
            assert R[:, 2] @ gz / np.linalg.norm(gz) == pytest.approx(np.cos(tilt))
            assert np.allclose(T[:3, 3], p)


def test_grasp_error_ignores_motion_along_the_axis():
    G = make_T(rot_x(0.2), [1.0, 2.0, 3.0])
    T = G.copy()
    T[:3, 3] += 0.3 * G[:3, 1] + 0.02 * G[:3, 0]
    err, ang = grasp_error(T, G)
    assert err == pytest.approx(0.02) and ang == pytest.approx(0.0, abs=1e-7)
    T[:3, :3] = G[:3, :3] @ rot_z(np.pi)  # y flipped: the same grasp
    assert grasp_error(T, G)[1] == pytest.approx(0.0, abs=1e-7)


def test_measurement_round_trip_and_tracker_confirms_after_two_hits(robot):
    T_cam_pipe = make_T(rot_z(0.4), [0.1, 0.2, 1.0])
    end = T_cam_pipe[:3, 3] - 0.5 * T_cam_pipe[:3, 0]
    doc = {
        "detected": True,
        "axis_point": T_cam_pipe[:3, 3].tolist(),
        "axis_dir": (-T_cam_pipe[:3, 0]).tolist(),
        "end_point": end.tolist(),
        "T_cam_pipe": T_cam_pipe.tolist(),
        "radius": 0.05,
    }
    from pipevision.stereo import StereoRig  # noqa: F401  (rig type only)

    class Rig:
        class left:
            fx = 300.0

        T_right_left = make_T(np.eye(3), [-0.28, 0, 0])

    m = measurement_from_json(doc, 1.5, Rig)  # type: ignore[arg-type]
    assert m.valid and np.allclose(m.T_cam_pipe, T_cam_pipe) and m.sigma_end_m > 0
    p, u, cov = grasp_measurement(m)
    assert np.allclose(p, T_cam_pipe[:3, 3]) and np.allclose(u, T_cam_pipe[:3, 0])
    assert np.all(np.linalg.eigvalsh(cov[:3, :3]) > 0)
    assert not measurement_from_json({"detected": False}, 0.0, Rig).valid  # type: ignore[arg-type]
    target = GraspTarget(robot.T_vehicle_cam)
    assert target.update(m, np.eye(4)).event == "init" and not target.valid
    target.update(m, np.eye(4))
    goal = target.goal(np.eye(4), np.eye(3), 1.6)
    p_world = robot.T_vehicle_cam[:3, :3] @ T_cam_pipe[:3, 3] + robot.T_vehicle_cam[:3, 3]
    assert target.valid and np.allclose(goal.T_world_grasp[:3, 3], p_world, atol=1e-6)


def test_nominal_covariance_grows_with_range():
    c1 = nominal_cov(np.array([0, 0, 1.0]), 300.0, 0.28, 0.25, 0.01)
    c2 = nominal_cov(np.array([0, 0, 2.0]), 300.0, 0.28, 0.25, 0.01)
    assert c2[2, 2] == pytest.approx(16 * c1[2, 2]) and c2[0, 0] == pytest.approx(4 * c1[0, 0])


@pytest.fixture(scope="module")
def tiny_renders(robot, small_rig):
    """The same pipe scene rendered at 162x120 in clear and very turbid water."""
    from pipevision.sim.render.renderer import Renderer

    scene = make_scene(robot, 1, arm=None, range_m=(0.8, 1.0), ends_in_view=False)
    rig = small_rig.scaled(0.5)
    return {
        w: Renderer(rig, w, robot=robot, pipe_segments=64, supersample=False).render(scene, 1)
        for w in ("clear", "very_turbid")
    }


def test_truth_perception_sees_clear_water_not_very_turbid(tiny_renders):
    clear, turbid = tiny_renders["clear"], tiny_renders["very_turbid"]
    p = TruthPerception(seed=3)
    ms = [p.measure(clear, 0.1 * i, np.zeros(7), clear.truth.gravity_cam) for i in range(20)]
    ok = [m for m in ms if m.valid]
    assert len(ok) >= 15  # 5 % random misses
    truth = clear.truth.pipes[0]
    for m in ok:
        e = m.axis_point - truth.axis_point
        assert np.linalg.norm(e - (e @ truth.axis_dir) * truth.axis_dir) < 0.05
        assert abs(m.axis_dir @ truth.axis_dir) > np.cos(0.08)
    mt = [p.measure(turbid, 0.1 * i, np.zeros(7), turbid.truth.gravity_cam) for i in range(20)]
    assert sum(m.valid for m in mt) <= 2
    assert all("visible" in m.reason or "missed" in m.reason for m in mt if not m.valid)


def test_campaign_table_and_csv(tmp_path):
    def res(cond, seed, ok, reason=""):
        return TrialResult(
            cond,
            seed,
            ok,
            reason,
            1.0,
            5.0,
            6.0,
            9.0,
            0.01,
            0.02,
            0.01,
            0.9,
            90,
            0.05,
            0.02,
            0.03,
            10.0,
        )

    rs = [res("a", 0, True), res("a", 1, False, "empty_grasp"), res("b", 0, False, "not_detected")]
    table = summary_table(rs, ["a", "b"])
    assert "| a | icat | 2 | 1 | 50% [" in table and "empty_grasp 1" in table
    assert "not_detected 1" in table
    write_csv(rs, tmp_path / "c.csv")
    import csv

    rows = list(csv.DictReader((tmp_path / "c.csv").open()))
    assert [r["condition"] for r in rows] == ["a", "a", "b"] and rows[1]["reason"] == "empty_grasp"
    lo, hi = wilson(19, 20)
    assert lo == pytest.approx(0.7639, abs=1e-3) and hi == pytest.approx(0.9911, abs=1e-3)
    assert math.isnan(wilson(0, 0)[0])


def test_conditions_and_config_errors():
    assert set(MISSION_CONDITIONS) >= {"bad_visibility_manual", "dvl_filtered_compensation"}
    assert mission_condition("no_dvl_no_compensation").dvl is False
    with pytest.raises(ConfigError, match="unknown mission condition 'x'"):
        mission_condition("x")
    with pytest.raises(ConfigError, match="image_scale must be"):
        TrialConfig(image_scale=0.3)
    with pytest.raises(ConfigError, match="multiple of the arm period"):
        TrialConfig(vision_rate_hz=7.0)


def test_gyro_noise_of_a_trial_reaches_the_plant_and_its_navigation():
    from pipevision.mission.loop import Trial
    from pipevision.sim.plant.sensors import GyroConfig

    assert TrialConfig().gyro_noise_std_rad_s == GyroConfig().noise_std_rad_s
    with pytest.raises(ConfigError, match="gyro_noise_std_rad_s must be >= 0"):
        TrialConfig(gyro_noise_std_rad_s=-0.01)
    tr = Trial(
        "dvl_filtered_compensation", TrialConfig(image_scale=0.125, gyro_noise_std_rad_s=0.06)
    )
    assert tr.plant.sensors.gyro.config.noise_std_rad_s == 0.06
    assert tr.plant.navigation.config.gyro_std_rad_s == 0.06
