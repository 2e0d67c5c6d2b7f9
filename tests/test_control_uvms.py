"""Tests of the free-floating UVMS kinematic model (Pinocchio) and the finite-difference helper."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from pipevision.control.numdiff import numerical_jacobian
from pipevision.control.uvms import DEFAULT_FRAMES, N_ARM, N_DOF, UvmsModel
from pipevision.errors import ModelError
from pipevision.robot import Q_ARM_GRASP
from pipevision.transforms import make_T


@pytest.fixture(scope="module")
def model():
    return UvmsModel.load()


def random_configuration(model, rng):
    R = Rotation.from_rotvec(rng.uniform(-0.5, 0.5, 3)).as_matrix()
    T = make_T(R, rng.uniform(-2.0, 2.0, 3))
    q = rng.uniform(model.q_min + 0.1, model.q_max - 0.1)
    return model.configuration(q, T), q, T


def rotation_log(R1, R0):
    return Rotation.from_matrix(R1 @ R0.T).as_rotvec()


def test_numerical_jacobian_on_vectors_and_manifolds():
    A = np.array([[1.0, 2.0, 0.0], [0.0, -1.0, 3.0]])
    np.testing.assert_allclose(numerical_jacobian(lambda x: A @ x + 1.0, np.ones(3)), A, atol=1e-8)

    def f(x):
        return np.array([np.sin(x[0]) * x[1]])

    np.testing.assert_allclose(
        numerical_jacobian(f, np.array([0.3, 2.0])), [[2.0 * np.cos(0.3), np.sin(0.3)]], atol=1e-8
    )

    def retract(x, d):  # a 1-D tangent on the unit circle embedded in R^2
        angle = np.arctan2(x[1], x[0]) + d[0]
        return np.array([np.cos(angle), np.sin(angle)])

    J = numerical_jacobian(lambda x: x, np.array([1.0, 0.0]), 1, retract=retract)
    np.testing.assert_allclose(J, [[0.0], [1.0]], atol=1e-8)


def test_configuration_round_trip(model):
    rng = np.random.default_rng(0)
    for _ in range(10):
        c, q, T = random_configuration(model, rng)
        assert c.shape == (model.nq,) == (14,)
        q2, T2 = model.split(c)
        np.testing.assert_allclose(q2, q, atol=1e-15)
        np.testing.assert_allclose(T2, T, atol=1e-12)


def test_velocity_order_is_arm_then_vehicle_in_the_vehicle_frame(model):
    rng = np.random.default_rng(1)
    c, q, T = random_configuration(model, rng)
    R = T[:3, :3]
    dt = 0.1
    qdot = rng.standard_normal(N_ARM)
    q2, T2 = model.split(model.integrate(c, np.concatenate([qdot, np.zeros(6)]), dt))
    np.testing.assert_allclose(q2, q + qdot * dt, atol=1e-14)
    np.testing.assert_allclose(T2, T, atol=1e-14)
    v_lin = np.array([0.3, -0.1, 0.2])  # body frame: the world displacement is R v dt
    q3, T3 = model.split(model.integrate(c, np.concatenate([np.zeros(7), v_lin, np.zeros(3)]), dt))
    np.testing.assert_allclose(T3[:3, 3], T[:3, 3] + R @ v_lin * dt, atol=1e-12)
    np.testing.assert_allclose(q3, q, atol=1e-15)
    w = np.array([0.1, 0.2, -0.3])  # body rates: R(t) = R exp(w dt)
    _, T4 = model.split(model.integrate(c, np.concatenate([np.zeros(10), w]), dt))
    np.testing.assert_allclose(T4[:3, :3], R @ Rotation.from_rotvec(w * dt).as_matrix(), atol=1e-12)
    np.testing.assert_allclose(T4[:3, 3], T[:3, 3], atol=1e-12)


def test_jacobian_structure(model):
    rng = np.random.default_rng(2)
    c, _, T = random_configuration(model, rng)
    kin = model.kinematics(c)
    R = T[:3, :3]
    Jv = kin.J("vehicle")
    assert Jv.shape == (6, N_DOF)
    np.testing.assert_array_equal(Jv[:, :N_ARM], 0.0)
    np.testing.assert_allclose(Jv[:3, N_ARM : N_ARM + 3], R, atol=1e-12)  # body -> world
    np.testing.assert_allclose(Jv[3:, N_ARM + 3 :], R, atol=1e-12)
    np.testing.assert_array_equal(kin.J("cam")[:, :N_ARM], 0.0)  # the camera is on the vehicle
    assert np.linalg.matrix_rank(kin.J("ee")[:, :N_ARM]) == 6
    np.testing.assert_allclose(kin.T_world_vehicle, T, atol=1e-12)


@pytest.mark.parametrize("frame", DEFAULT_FRAMES)
def test_frame_jacobians_against_finite_differences(model, frame):
    rng = np.random.default_rng(3)

    def retract(c, d):
        return model.integrate(c, d)

    for _ in range(3):
        c, _, _ = random_configuration(model, rng)
        J = model.kinematics(c).J(frame)
        Jp = numerical_jacobian(
            lambda x: model.kinematics(x).T(frame)[:3, 3], c, N_DOF, retract=retract
        )
        Jw = numerical_jacobian(
            lambda x: model.kinematics(x).T(frame)[:3, :3],
            c,
            N_DOF,
            retract=retract,
            difference=rotation_log,
        )
        np.testing.assert_allclose(J[:3], Jp, atol=1e-7)
        np.testing.assert_allclose(J[3:], Jw, atol=1e-7)


def test_point_jacobian_against_finite_differences(model):
    rng = np.random.default_rng(4)
    c, _, _ = random_configuration(model, rng)
    p = np.array([-0.075, 0.0, 0.07])
    Jn = numerical_jacobian(
        lambda x: model.kinematics(x).point("arm_link_3", p),
        c,
        N_DOF,
        retract=lambda x, d: model.integrate(x, d),
    )
    np.testing.assert_allclose(model.kinematics(c).point_jacobian("arm_link_3", p), Jn, atol=1e-7)


def test_model_matches_the_fixed_base_robot_model(model):
    c = model.configuration(Q_ARM_GRASP, np.eye(4))
    kin = model.kinematics(c)
    fk = model.robot.fk(Q_ARM_GRASP)
    for frame in ("ee", "cam", "arm_link_3"):
        np.testing.assert_allclose(kin.T(frame), fk[frame], atol=1e-12)
    np.testing.assert_array_equal(model.q_min, model.robot.q_min)
    assert model.model.nv == N_DOF and model.nq == 14


def test_shape_errors(model):
    with pytest.raises(ModelError, match=r"q_arm: expected shape \(7,\)"):
        model.configuration(np.zeros(6), np.eye(4))
    with pytest.raises(ModelError, match=r"y_dot: expected shape \(13,\)"):
        model.integrate(model.configuration(np.zeros(7), np.eye(4)), np.zeros(12))
    with pytest.raises(ModelError, match="UvmsModel.configuration"):
        model.kinematics(np.zeros(13))
