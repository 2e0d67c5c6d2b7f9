import math
from dataclasses import replace

import numpy as np
import pytest

from pipevision.errors import ConfigError, ModelError
from pipevision.sim.plant.arm_plant import ArmLimits, ArmPlant, Gripper, GripperConfig
from pipevision.sim.plant.clock import MultiRateClock, period_steps
from pipevision.sim.plant.plant import Plant, PlantConfig
from pipevision.sim.plant.sensors import DvlConfig, SensorSuiteConfig
from pipevision.vehicle_params import ThrusterParams

N = 7
LIMITS = ArmLimits(np.full(N, -2.0), np.full(N, 2.0), np.full(N, 0.5))
ZERO_Q = np.zeros(N)


def _plant(**kw) -> Plant:
    p = Plant(PlantConfig(**kw), LIMITS)
    p.reset((0.0, 0.0, 2.0))
    return p


def _track(plant: Plant, ref_fn, seconds: float, skip_s: float = 0.0) -> np.ndarray:
    """Step at 100 Hz with nu_ref = ref_fn(t); return true nu minus reference, after skip_s."""
    errs = []
    for k in range(round(seconds / 0.01)):
        t = k * 0.01
        ref = np.asarray(ref_fn(t), dtype=float)
        plant.step(ref, ZERO_Q, 0.01)
        if t >= skip_s:
            errs.append(plant.vehicle.nu - ref)
    return np.array(errs)


# ---------------------------------------------------------------- vehicle behaviour
def test_dead_band_makes_small_surge_references_track_badly():
    """0.02 m/s surge with perfect feedback: stick-slip with a dead band, exact without."""
    ref = [0.02, 0, 0, 0, 0, 0]
    errs = {}
    for db in (0.0, 4.0):
        plant = _plant(thrusters=ThrusterParams(dead_band_N=db), dcl_feedback="truth")
        errs[db] = _track(plant, lambda t: ref, 60.0, skip_s=10.0)[:, 0]
    rms = {db: float(np.sqrt(np.mean(e**2))) for db, e in errs.items()}
    assert rms[0.0] < 2e-4  # without: within 1 % of the reference
    assert rms[4.0] > 10 * rms[0.0]  # with: a limit cycle
    assert np.abs(errs[4.0]).max() > 0.2 * 0.02  # of more than 20 % of the reference


def test_dead_band_hardly_matters_for_large_references():
    ref = [0.3, 0, 0, 0, 0, 0]
    plant = _plant(dcl_feedback="truth")
    e = _track(plant, lambda t: ref, 30.0, skip_s=15.0)[:, 0]
    assert np.sqrt(np.mean(e**2)) < 0.01 * 0.3


def test_surge_step_with_navigation_feedback_holds_depth_and_heading():
    plant = _plant()
    e = _track(plant, lambda t: [0.2, 0, 0, 0, 0, 0], 30.0, skip_s=15.0)
    assert abs(e[:, 0].mean()) < 0.01  # DVL-aided feedback: right on average
    assert abs(plant.vehicle.p_ned[2] - 2.0) < 0.05  # buoyancy compensated
    assert abs(plant.vehicle.rpy[2]) < 0.05
    assert np.abs(plant.vehicle.rpy[:2]).max() < 0.02  # passive roll and pitch stay level


def test_no_dvl_campaign_tracks_worse():
    def ref(t):
        return [0.05 * math.sin(0.3 * t), 0.03 * math.cos(0.2 * t), 0, 0, 0, 0]

    rms = {}
    for dvl in (True, False):
        sensors = SensorSuiteConfig(dvl=DvlConfig(enabled=dvl), seed=3)
        e = _track(_plant(sensors=sensors), ref, 40.0, skip_s=5.0)
        rms[dvl] = np.sqrt(np.mean(e[:, :2] ** 2))
    assert rms[False] > 1.5 * rms[True]


def test_feedback_filter_attenuates_the_gyro_noise():
    std = {}
    for filt in (False, True):
        plant = _plant(feedback_filter=filt)
        fb = []
        for _ in range(1000):
            plant.step(np.zeros(6), ZERO_Q, 0.01)
            fb.append(plant.nu_feedback[3:].copy())
        std[filt] = np.array(fb)[200:].std(axis=0)
    a = plant._fb_filter.alpha
    np.testing.assert_allclose(std[True] / std[False], math.sqrt(a / (2 - a)), rtol=0.15)


def test_same_seed_same_trajectory():
    runs = []
    for _ in range(2):
        plant = _plant()
        _track(plant, lambda t: [0.1, 0.0, 0.0, 0.0, 0.0, 0.05], 5.0)
        runs.append(plant.vehicle.x)
    assert runs[0] == runs[1]


def test_measurements_and_truth_snapshots():
    plant = _plant(sensors=SensorSuiteConfig(dvl=DvlConfig(enabled=False)))
    for _ in range(50):
        plant.step(np.array([0.1, 0, 0, 0, 0, 0]), ZERO_Q, 0.02)
    m, tr = plant.measurements(), plant.truth()
    assert m.t_s == pytest.approx(1.0)
    assert not m.dvl.valid and m.gyro.valid and m.ahrs.valid and m.depth.valid
    assert m.nav.nu.shape == (6,) and m.nu_feedback.shape == (6,)
    assert tr.thrust_N.shape == (8,) and tr.vehicle.p_ned.shape == (3,)
    np.testing.assert_allclose(tr.tau_body, plant.thrusters.B @ tr.thrust_N)


def test_arm_reaction_turns_the_vehicle_the_other_way():
    """With coupling, spinning joint 1 about a vertical axis yaws the vehicle backwards."""
    plant = _plant(dcl_feedback="truth")
    c = 5.0  # kg m^2 of arm inertia about the vehicle z axis, joint 1 axis vertical
    M_vq = np.zeros((6, N))
    M_vq[5, 0] = c
    plant.set_arm_coupling(M_vq)
    qd = np.zeros(N)
    qd[0] = 0.3
    for _ in range(40):  # 0.4 s
        plant.step(np.zeros(6), qd, 0.01)
    dq = plant.arm.qdot[0]
    assert dq > 0.25
    r = plant.vehicle.nu[5]
    expected = (
        -c * dq / (plant.config.vehicle.inertia_kg_m2[2] + plant.config.vehicle.added_mass[5])
    )
    assert r == pytest.approx(expected, rel=0.2)
    plant.set_arm_coupling(None)
    with pytest.raises(ConfigError, match=r"M_vq must be \(6, 7\)"):
        plant.set_arm_coupling(np.zeros((6, 3)))


def test_reset_starts_a_new_trial():
    plant = _plant()
    plant.gripper.set_command(1)
    for _ in range(100):
        plant.step(np.array([0.2, 0, 0, 0, 0, 0.1]), np.full(N, 0.1), 0.01)
    plant.reset((1.0, 2.0, 3.0), (0.0, 0.0, 0.5), q0=np.full(N, 0.3))
    assert plant.t_s == 0.0 and plant.gripper.angle_rad == 0.0 and plant.gripper.command == 0
    np.testing.assert_allclose(plant.vehicle.p_ned, [1.0, 2.0, 3.0])
    np.testing.assert_allclose(plant.vehicle.nu, 0.0)
    np.testing.assert_allclose(plant.arm.q, 0.3)
    np.testing.assert_allclose(plant.measurements().nav.p_ned, [1.0, 2.0, 3.0])
    np.testing.assert_allclose(plant.thrusters.thrust_N, 0.0)


def test_step_rejects_a_dt_that_is_not_a_multiple_of_the_base_step():
    plant = _plant()
    with pytest.raises(ConfigError, match="multiple of the base step"):
        plant.step(np.zeros(6), ZERO_Q, 0.015)


# ---------------------------------------------------------------- clock
def test_multi_rate_clock_fires_tasks_every_k_steps():
    clock = MultiRateClock(0.01)
    log: list[tuple[str, int]] = []
    clock.add_task("fast", 1, lambda: log.append(("fast", clock.step_index)))
    clock.add_task("slow", 4, lambda: log.append(("slow", clock.step_index)))
    clock.add_task("late", 4, lambda: log.append(("late", clock.step_index)), offset=3)
    for _ in range(9):
        assert clock.due("slow") == (clock.step_index % 4 == 0)
        clock.tick()
    assert [k for n, k in log if n == "slow"] == [0, 4, 8]
    assert [k for n, k in log if n == "late"] == [3, 7]
    assert [n for n, k in log if k == 4] == ["fast", "slow"]  # registration order
    assert clock.t == pytest.approx(0.09)
    with pytest.raises(ConfigError, match="already registered"):
        clock.add_task("fast", 2, lambda: None)


def test_period_steps_needs_a_rate_that_divides_the_base_rate():
    assert period_steps(50.0, 200.0) == 4
    with pytest.raises(ConfigError, match="must divide the base rate"):
        period_steps(30.0, 100.0, "dvl")
    with pytest.raises(ConfigError, match="must divide the base rate"):
        Plant(PlantConfig(base_rate_hz=100.0, vehicle_rate_hz=40.0), LIMITS)


# ---------------------------------------------------------------- arm
def test_joint_velocity_loop_tracks_with_a_fast_first_order_like_response():
    arm = ArmPlant(LIMITS, q0=np.zeros(N))
    ref = np.full(N, 0.2)
    v = []
    for _ in range(100):
        arm.step(ref, 0.01)
        v.append(arm.qdot[0])
    v = np.array(v)
    assert v[14] > 0.95 * 0.2  # within 0.15 s
    assert v[-1] == pytest.approx(0.2, rel=1e-3)
    assert v.max() < 0.2 * 1.1  # little overshoot
    np.testing.assert_allclose(arm.q, 0.2 * 1.0, atol=0.03)


def test_joint_speed_and_position_limits_hold():
    arm = ArmPlant(LIMITS, q0=np.full(N, 1.5))
    for _ in range(300):  # 3 s at the speed limit: hits q_max = 2 after 1 s
        arm.step(np.full(N, 5.0), 0.01)
        assert np.all(np.abs(arm.qdot) <= 0.5 + 1e-12)
    np.testing.assert_allclose(arm.q, 2.0)
    np.testing.assert_allclose(arm.qdot, 0.0)
    for _ in range(50):  # driving back out of the limit works at once
        arm.step(np.full(N, -0.3), 0.01)
    assert np.all(arm.q < 2.0 - 0.05)


def test_arm_limits_from_a_robot_model_and_errors():
    pytest.importorskip("pinocchio")
    robot_mod = pytest.importorskip("pipevision.robot")
    robot = robot_mod.RobotModel.load()
    lim = ArmLimits.from_robot(robot)
    np.testing.assert_allclose(lim.q_max, robot.q_max)
    np.testing.assert_allclose(lim.qdot_max, robot.qdot_max)
    with pytest.raises(ModelError, match="lacks q_min, q_max or qdot_max"):
        ArmLimits.from_robot(object())
    with pytest.raises(ConfigError, match="q_min < q_max"):
        ArmLimits(np.ones(2), np.zeros(2), np.ones(2))


# ---------------------------------------------------------------- gripper
def _close(gripper: Gripper, seconds: float) -> tuple[np.ndarray, np.ndarray]:
    angles, currents = [], []
    for _ in range(round(seconds / 0.01)):
        gripper.step(0.01)
        angles.append(gripper.angle_rad)
        currents.append(gripper._current)
    return np.array(angles), np.array(currents)


def test_gripper_current_rises_when_the_fingers_meet_the_pipe():
    cfg = GripperConfig()
    g = Gripper(cfg)
    g.contact_angle_rad = 0.6
    g.set_command(1)
    angles, currents = _close(g, 3.0)
    t_contact = 0.6 / cfg.speed_rad_s
    k = round(t_contact / 0.01)
    assert currents[k - 20] == pytest.approx(cfg.free_current_A, rel=0.05)  # free motion
    assert np.abs(angles[k:] - 0.6).max() < 1e-9  # the fingers stop on the pipe
    assert currents[-1] == pytest.approx(cfg.stall_current_A, rel=0.01)  # motor stalls
    assert g.stalled and g.in_contact
    # the rise is quick: past half the stall current within 0.3 s of contact
    assert currents[k + 30] > 0.5 * cfg.stall_current_A
    g.set_command(0)
    _, currents = _close(g, 0.5)
    assert currents[-1] < 0.01 and g.angle_rad == pytest.approx(0.6)  # holds, no current


def test_gripper_closing_on_nothing_ends_at_the_stop():
    cfg = GripperConfig()
    g = Gripper(cfg)
    g.set_command(1)
    angles, currents = _close(g, 5.0)
    assert angles[-1] == pytest.approx(cfg.closed_angle_rad)
    assert currents[-1] == pytest.approx(cfg.stall_current_A, rel=0.01)
    g.set_command(-1)
    angles, _ = _close(g, 1.0)
    assert angles[-1] == pytest.approx(cfg.closed_angle_rad - cfg.speed_rad_s * 1.0, abs=0.011)
    with pytest.raises(ConfigError, match="must be -1, 0 or \\+1"):
        g.set_command(2)


def test_gripper_current_reading_is_noisy_but_unbiased():
    g = Gripper(GripperConfig(current_noise_A=0.02), seed=1)
    g.set_command(1)
    _close(g, 0.5)
    reads = np.array([g.current_A for _ in range(2000)])
    assert reads.std() == pytest.approx(0.02, rel=0.1)
    assert reads.mean() == pytest.approx(g._current, abs=2e-3)


def test_plant_drives_arm_and_gripper():
    plant = _plant()
    plant.gripper.contact_angle_rad = 0.3
    plant.gripper.set_command(1)
    qd = np.zeros(N)
    qd[2] = 0.2
    for _ in range(200):
        plant.step(np.zeros(6), qd, 0.01)
    assert plant.arm.q[2] == pytest.approx(0.2 * 2.0, abs=0.03)
    assert plant.measurements().gripper_current_A > 1.0
    assert plant.truth().gripper_in_contact


def test_plant_default_limits_come_from_the_robot_model():
    pytest.importorskip("pinocchio")
    robot_mod = pytest.importorskip("pipevision.robot")
    plant = Plant(replace(PlantConfig(), base_rate_hz=100.0))
    np.testing.assert_allclose(plant.arm.limits.qdot_max, robot_mod.RobotModel.load().qdot_max)
