"""Tests of the control tasks: Jacobians against finite differences, activations, references."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from pipevision.control.icat import tpik
from pipevision.control.numdiff import numerical_jacobian
from pipevision.control.tasks import TaskContext, lower_bound, upper_bound
from pipevision.control.tasks_arm import (
    ArmShapeTask,
    EndEffectorOrientationTask,
    EndEffectorPositionTask,
    JointLimitsTask,
    ManipulabilityTask,
    manipulability,
    manipulability_gradient,
)
from pipevision.control.tasks_camera import CameraCenteringTask, ElbowOcclusionTask
from pipevision.control.tasks_vehicle import (
    AltitudeTask,
    HorizontalAttitudeTask,
    UnderactuationTask,
    VehicleHeadingTask,
    VehicleMotionTask,
    VehiclePositionTask,
    heading,
)
from pipevision.control.uvms import N_ARM, N_DOF, UvmsModel
from pipevision.robot import Q_ARM_GRASP
from pipevision.transforms import make_T, rot_x, rot_y, rot_z, wrap_pi


@pytest.fixture(scope="module")
def model():
    return UvmsModel.load()


def random_state(model, rng):
    """A configuration around the grasp and goals a few tens of cm away."""
    R = (
        rot_z(rng.uniform(-1.0, 1.0))
        @ rot_y(rng.uniform(-0.2, 0.2))
        @ rot_x(rng.uniform(-0.2, 0.2))
    )
    c = model.configuration(
        Q_ARM_GRASP + rng.uniform(-0.4, 0.4, 7), make_T(R, rng.uniform(-1, 1, 3))
    )
    kin = model.kinematics(c)
    p_ee = kin.T("ee")[:3, 3]
    ctx = TaskContext(
        v_measured=rng.standard_normal(6),
        T_world_grasp=make_T(
            Rotation.random(random_state=rng).as_matrix(), p_ee + rng.uniform(-0.3, 0.3, 3)
        ),
        p_world_target=p_ee + rng.uniform(-0.2, 0.2, 3),
        p_world_vehicle_goal=rng.uniform(-1, 1, 3),
        heading_goal=float(rng.uniform(-3, 3)),
        floor_z=float(kin.T_world_vehicle[2, 3] + rng.uniform(0.5, 2.0)),
    )
    return c, ctx


def reactive_tasks(model):
    return [
        JointLimitsTask(model.q_min, model.q_max),
        ManipulabilityTask(),
        ElbowOcclusionTask(),
        CameraCenteringTask(),
        EndEffectorPositionTask(),
        ArmShapeTask(np.zeros(7)),
        HorizontalAttitudeTask(),
        AltitudeTask(),
        VehiclePositionTask(),
        VehicleHeadingTask(),
    ]


@pytest.mark.parametrize("index", range(10))
def test_task_jacobian_against_finite_differences(model, index):
    task = reactive_tasks(model)[index]
    rng = np.random.default_rng(index)
    diff = (lambda a, b: wrap_pi(a - b)) if task.name == "vehicle_heading" else None

    def retract(c, d):
        return model.integrate(c, d)

    for _ in range(3):
        c, ctx = random_state(model, rng)
        out = task.evaluate(model.kinematics(c), ctx)
        assert out.J.shape == (task.dim, N_DOF) == (out.dim, N_DOF)
        assert out.x.shape == out.xdot.shape == out.a.shape == (task.dim,)
        assert np.all((out.a >= 0.0) & (out.a <= 1.0))
        Jn = numerical_jacobian(
            lambda x, ctx=ctx: task.evaluate(model.kinematics(x), ctx).x,
            c,
            N_DOF,
            retract=retract,
            difference=diff,
        )
        np.testing.assert_allclose(out.J, Jn, atol=2e-7 * max(1.0, np.abs(Jn).max()))


def test_orientation_task_jacobian_is_the_angular_velocity(model):
    rng = np.random.default_rng(20)
    task = EndEffectorOrientationTask()
    for _ in range(3):
        c, ctx = random_state(model, rng)
        out = task.evaluate(model.kinematics(c), ctx)
        Jn = numerical_jacobian(
            lambda x: model.kinematics(x).T("ee")[:3, :3],
            c,
            N_DOF,
            retract=lambda x, d: model.integrate(x, d),
            difference=lambda a, b: Rotation.from_matrix(a @ b.T).as_rotvec(),
        )
        np.testing.assert_allclose(out.J, Jn, atol=1e-7)
        # the misalignment: rotating by it brings ee onto the goal
        R_ee = model.kinematics(c).T("ee")[:3, :3]
        np.testing.assert_allclose(
            Rotation.from_rotvec(out.x).as_matrix() @ R_ee, ctx.T_world_grasp[:3, :3], atol=1e-10
        )


def test_manipulability_gradient_against_finite_differences(model):
    rng = np.random.default_rng(21)
    for _ in range(5):
        c, _ = random_state(model, rng)
        q, T = model.split(c)

        def mu_of_q(qq, T=T):
            return manipulability(model.kinematics(model.configuration(qq, T)).J("ee")[:, :N_ARM])

        mu, grad = manipulability_gradient(model.kinematics(c).J("ee")[:, :N_ARM])
        assert mu == pytest.approx(mu_of_q(q))
        np.testing.assert_allclose(grad, numerical_jacobian(mu_of_q, q)[0], atol=1e-8)
        # the vehicle pose does not change mu
        c2 = model.configuration(q, make_T(rot_z(1.0) @ rot_x(0.3), [3.0, -2.0, 1.0]))
        assert manipulability(model.kinematics(c2).J("ee")[:, :N_ARM]) == pytest.approx(mu)


def test_inequality_activations_and_references():
    a, x = lower_bound(np.array([0.0, 1.0, 1.25, 1.5, 2.0]), 1.0, 0.5, 2.0)
    np.testing.assert_allclose(a, [1.0, 1.0, 0.5, 0.0, 0.0])
    np.testing.assert_allclose(x, 2.0 * (1.5 - np.array([0.0, 1.0, 1.25, 1.5, 2.0])))
    a, x = upper_bound(np.array([0.0, 0.5, 0.75, 1.0, 2.0]), 1.0, 0.5, 1.0)
    np.testing.assert_allclose(a, [0.0, 0.0, 0.5, 1.0, 1.0])
    assert np.all(x[a > 0] < 0)  # towards the released side


def test_joint_limits_activation(model):
    task = JointLimitsTask(model.q_min, model.q_max, margin=0.05, width=0.15)
    q = 0.5 * (model.q_min + model.q_max)
    q[1] = model.q_min[1] + 0.05  # fully active, pushed up
    q[3] = model.q_max[3] - 0.125  # half-way in the transition, pushed down
    out = task.evaluate(model.kinematics(model.configuration(q, np.eye(4))), TaskContext())
    assert out.a[1] == pytest.approx(1.0) and out.xdot[1] > 0
    assert out.a[3] == pytest.approx(0.5) and out.xdot[3] < 0
    assert np.all(out.a[[0, 2, 4, 5, 6]] == 0.0)


def test_tasks_without_their_goal_are_inactive(model):
    kin = model.kinematics(model.configuration(Q_ARM_GRASP, np.eye(4)))
    empty = TaskContext()
    for task in (
        EndEffectorPositionTask(),
        EndEffectorOrientationTask(),
        CameraCenteringTask(),
        ElbowOcclusionTask(),
        AltitudeTask(),
        VehiclePositionTask(),
        VehicleHeadingTask(),
    ):
        out = task.evaluate(kin, empty)
        assert np.all(out.a == 0.0), task.name
    behind = TaskContext(p_world_target=np.array([-3.0, 0.0, 0.0]))  # behind the camera
    assert np.all(CameraCenteringTask().evaluate(kin, behind).a == 0.0)


def test_camera_centering_of_a_centred_and_an_offset_target(model):
    kin = model.kinematics(model.configuration(Q_ARM_GRASP, np.eye(4)))
    T_cam = kin.T("cam")
    centred = T_cam[:3, :3] @ np.array([0.0, 0.0, 1.0]) + T_cam[:3, 3]
    out = CameraCenteringTask().evaluate(kin, TaskContext(p_world_target=centred))
    np.testing.assert_allclose(out.x, 0.0, atol=1e-12)
    assert np.all(out.a == 0.0)
    offset = T_cam[:3, :3] @ np.array([0.3, -0.2, 1.0]) + T_cam[:3, 3]
    out = CameraCenteringTask().evaluate(kin, TaskContext(p_world_target=offset))
    np.testing.assert_allclose(out.x, [0.3, -0.2], atol=1e-12)
    np.testing.assert_allclose(out.a, 1.0)
    np.testing.assert_allclose(out.xdot, [-0.15, 0.1])


def test_non_reactive_vehicle_tasks(model):
    kin = model.kinematics(model.configuration(Q_ARM_GRASP, np.eye(4)))
    v = np.arange(6.0)
    under = UnderactuationTask().evaluate(kin, TaskContext(v_measured=v))
    np.testing.assert_array_equal(under.J[:, N_ARM:], np.eye(6))
    np.testing.assert_array_equal(under.J[:, :N_ARM], 0.0)
    np.testing.assert_array_equal(under.xdot, v)
    np.testing.assert_array_equal(under.a, [0, 0, 0, 1, 1, 0])
    still = VehicleMotionTask().evaluate(kin, TaskContext(v_measured=v))
    np.testing.assert_array_equal(still.xdot, 0.0)
    np.testing.assert_array_equal(still.a, 1.0)
    assert heading(rot_z(0.7) @ rot_y(0.2) @ rot_x(-0.1)) == pytest.approx(0.7)


def test_joint_limits_hold_against_a_shape_beyond_them(model):
    """Joint limits above a preferred shape outside them: the arm stops at the margin."""
    jl = JointLimitsTask(model.q_min, model.q_max, margin=0.05, width=0.15, gain=2.0)
    beyond = model.q_max + 0.5
    shape = ArmShapeTask(beyond, gain=1.0, qdot_max=1.0)
    c = model.configuration(Q_ARM_GRASP, np.eye(4))
    ctx = TaskContext()
    final = (np.eye(N_DOF), np.ones(N_DOF), np.zeros(N_DOF))
    dt, worst = 0.05, np.inf
    for _ in range(300):
        kin = model.kinematics(c)
        levels = [(o.J, o.a, o.xdot) for o in (jl.evaluate(kin, ctx), shape.evaluate(kin, ctx))]
        ydot = tpik(levels + [final], N_DOF)
        c = model.integrate(c, ydot, dt)
        worst = min(worst, float(np.min(model.q_max - model.split(c)[0])))
    q = model.split(c)[0]
    assert worst > 0.0  # never past a limit
    np.testing.assert_array_less(q, model.q_max - 0.05 + 0.02)  # held near the active margin
    np.testing.assert_array_less(model.q_max - 0.2, q)  # and as far as the limits allow
