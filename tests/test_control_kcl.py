"""Tests of the kinematic control layer: TPIK 1 / TPIK 2, underactuation, multirate, closed loop."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from pipevision.control.action import Action, ActionManager
from pipevision.control.kcl import KclConfig, KinematicControl
from pipevision.control.maris import Q_ARM_STOW, Q_ARM_TRANSPORT, maris_actions
from pipevision.control.tasks import TaskContext
from pipevision.control.tasks_arm import EndEffectorPositionTask
from pipevision.control.uvms import N_ARM, UvmsModel
from pipevision.errors import ConfigError
from pipevision.robot import Q_ARM_GRASP
from pipevision.transforms import make_T, rot_z


@pytest.fixture(scope="module")
def model():
    return UvmsModel.load()


@pytest.fixture(scope="module")
def grasp_goal(model):
    """Grasp pose and camera target: where the ee is at Q_ARM_GRASP, turned 0.3 rad about z."""
    T = model.kinematics(model.configuration(Q_ARM_GRASP, np.eye(4))).T("ee") @ make_T(
        rot_z(0.3), np.zeros(3)
    )
    return T, T[:3, 3].copy()


def grasp_context(grasp_goal, v):
    T, p = grasp_goal
    return TaskContext(v_measured=v, T_world_grasp=T, p_world_target=p)


def test_non_actuated_dofs_take_their_measured_velocity(model, grasp_goal):
    actions = maris_actions(model)
    actions.set_action("grasp", -10.0)
    kcl = KinematicControl(model, actions)
    rng = np.random.default_rng(0)
    c = model.configuration(Q_ARM_STOW, make_T(rot_z(0.4), [-0.5, 0.3, -0.2]))
    for _ in range(5):
        v = 0.1 * rng.standard_normal(6)
        ctx = grasp_context(grasp_goal, v)
        out = kcl.step(c, ctx, 0.0)
        kcl.reset()
        # TPIK 1: roll and pitch (non-actuated) at their measurement, the rest free
        np.testing.assert_allclose(out.rho_vehicle[N_ARM + 3 : N_ARM + 5], v[3:5], atol=1e-12)
        assert np.abs(out.rho_vehicle[N_ARM:][[0, 1, 2, 5]] - v[[0, 1, 2, 5]]).max() > 1e-3
        np.testing.assert_array_equal(out.v_ref[3:5], v[3:5])
        # TPIK 2: the whole vehicle velocity imposed
        np.testing.assert_allclose(out.rho_arm[N_ARM:], v, atol=1e-12)
        np.testing.assert_array_equal(out.qdot_ref, out.rho_arm[:N_ARM])


def test_arm_reference_compensates_the_measured_vehicle_velocity(model, grasp_goal):
    """TPIK 2 with one ee task: the ee moves at its reference whatever the vehicle does."""
    task = EndEffectorPositionTask(gain=0.5, v_max=1.0)
    actions = ActionManager([[task]], [Action.of("reach", "ee_position")])
    actions.set_action("reach", -10.0)
    kcl = KinematicControl(model, actions, KclConfig(saturate=False))
    c = model.configuration(Q_ARM_GRASP + 0.1, np.eye(4))
    kin = model.kinematics(c)
    rng = np.random.default_rng(1)
    for _ in range(5):
        ctx = grasp_context(grasp_goal, 0.05 * rng.standard_normal(6))
        levels = actions.evaluate(kin, ctx, 0.0)
        ydot = np.concatenate([kcl.tpik_arm(kin, ctx, levels)[:N_ARM], ctx.v_measured])
        xdot_ref = task.evaluate(kin, ctx).xdot
        np.testing.assert_allclose(kin.J("ee")[:3] @ ydot, xdot_ref, atol=1e-9)


def test_each_tpik_runs_at_its_own_rate(model, grasp_goal):
    actions = maris_actions(model)
    actions.set_action("grasp", 0.0)
    kcl = KinematicControl(model, actions, KclConfig(vehicle_period=0.1, arm_period=0.02))
    c = model.configuration(Q_ARM_STOW, np.eye(4))
    v = np.zeros(6)
    flags, outs = [], []
    dt = 0.01
    for k in range(40):
        out = kcl.step(c, grasp_context(grasp_goal, v), k * dt)
        flags.append((out.vehicle_updated, out.arm_updated))
        outs.append(out)
        c = model.integrate(c, np.concatenate([out.qdot_ref, out.v_ref]), dt)
        v = out.v_ref
    vehicle = [k for k, f in enumerate(flags) if f[0]]
    arm = [k for k, f in enumerate(flags) if f[1]]
    assert vehicle == [0, 10, 20, 30]
    assert arm == list(range(0, 40, 2))
    for k in range(1, 40):
        if not flags[k][0]:
            np.testing.assert_array_equal(outs[k].v_ref, outs[k - 1].v_ref)  # held
        if not flags[k][1]:
            np.testing.assert_array_equal(outs[k].qdot_ref, outs[k - 1].qdot_ref)


def test_saturation_limits_the_references(model, grasp_goal):
    actions = maris_actions(model)
    actions.set_action("grasp", -10.0)
    cfg = KclConfig(v_max=(0.05,) * 6, qdot_scale=0.2)
    kcl = KinematicControl(model, actions, cfg)
    c = model.configuration(Q_ARM_STOW, make_T(rot_z(0.5), [-1.0, 0.5, -0.5]))
    out = kcl.step(c, grasp_context(grasp_goal, np.zeros(6)), 0.0)
    assert np.all(np.abs(out.qdot_ref) <= 0.2 * model.qdot_max + 1e-12)
    assert np.all(np.abs(out.v_ref[[0, 1, 2, 5]]) <= 0.05 + 1e-12)
    assert np.abs(out.v_ref).max() > 0.04  # it is saturating, not idle
    with pytest.raises(ConfigError, match="need 6 entries"):
        KinematicControl(model, actions, KclConfig(v_max=(0.1,) * 5))


STARTS = [
    (Q_ARM_STOW, (-0.8, 0.4, -0.3), -0.4),
    (Q_ARM_TRANSPORT, (-0.2, -0.5, -0.5), 0.5),
    (np.zeros(7), (-0.6, 0.2, 0.1), 0.2),
    (Q_ARM_STOW + np.array([0.3, -0.2, 0.2, -0.3, 0.2, 0.3, -0.3]), (0.1, 0.6, -0.4), -0.6),
]


@pytest.mark.parametrize("start", range(len(STARTS)))
def test_closed_loop_grasp_reaches_the_pose_within_joint_limits(model, grasp_goal, start):
    """Integrate the references (ideal DCLs: the vehicle moves at v_ref) from several starts."""
    q0, p0, yaw0 = STARTS[start]
    actions = maris_actions(model)
    kcl = KinematicControl(model, actions)
    c = model.configuration(q0, make_T(rot_z(yaw0), np.array(p0)))
    actions.set_action("grasp", 0.0)
    v, dt, margin = np.zeros(6), 0.05, np.inf
    for k in range(500):
        out = kcl.step(c, grasp_context(grasp_goal, v), k * dt)
        v = out.v_ref
        c = model.integrate(c, np.concatenate([out.qdot_ref, v]), dt)
        q = model.split(c)[0]
        margin = min(margin, float(np.min(np.minimum(q - model.q_min, model.q_max - q))))
    T_ee = model.kinematics(c).T("ee")
    T_goal = grasp_goal[0]
    assert np.linalg.norm(T_ee[:3, 3] - T_goal[:3, 3]) < 0.005
    assert Rotation.from_matrix(T_ee[:3, :3].T @ T_goal[:3, :3]).magnitude() < np.radians(1.0)
    assert margin > 0.0


def test_inactive_inequality_tasks_change_nothing(model, grasp_goal):
    """At mid-range joints, good manipulability and a clear view the grasp's inequality tasks
    are released (a_i = 0): the references equal those of the hierarchy without them."""
    actions = maris_actions(model)
    actions.set_action("grasp", -10.0)
    kcl = KinematicControl(model, actions)
    c = model.configuration(0.5 * (Q_ARM_STOW + Q_ARM_GRASP), make_T(rot_z(0.2), [-0.3, 0.2, -0.1]))
    kin = model.kinematics(c)
    ctx = grasp_context(grasp_goal, np.array([0.02, -0.01, 0.0, 0.01, -0.01, 0.02]))
    levels = actions.evaluate(kin, ctx, 0.0)
    released = {"joint_limits", "manipulability", "occlusion"}
    names = [lv.outputs[0].name for lv in levels]
    assert released <= set(names)
    assert all(not lv.a.any() for lv in levels if lv.outputs[0].name in released)
    kept = [lv for lv in levels if lv.outputs[0].name not in released]
    for solve in (kcl.tpik_vehicle, kcl.tpik_arm):
        np.testing.assert_array_equal(solve(kin, ctx, levels), solve(kin, ctx, kept))
