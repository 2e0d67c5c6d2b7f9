"""Tests of actions: the unified hierarchy, the time-based activation a_p, smooth action changes."""

from __future__ import annotations

import numpy as np
import pytest

from pipevision.control.action import Action, ActionManager
from pipevision.control.kcl import KinematicControl
from pipevision.control.maris import GRASP, Q_ARM_STOW, SURVEY, TRANSPORT, maris_actions
from pipevision.control.tasks import TaskContext
from pipevision.control.tasks_arm import ArmShapeTask, EndEffectorPositionTask
from pipevision.control.uvms import UvmsModel
from pipevision.errors import ConfigError
from pipevision.robot import Q_ARM_GRASP
from pipevision.transforms import make_T, rot_z


@pytest.fixture(scope="module")
def model():
    return UvmsModel.load()


def small_manager(T=2.0):
    levels = [
        [EndEffectorPositionTask()],
        [ArmShapeTask(np.zeros(7), name="a"), ArmShapeTask(np.ones(7), name="b")],
    ]
    actions = [Action.of("one", "ee_position", "a"), Action.of("two", "ee_position", "b")]
    return ActionManager(levels, actions, transition_time=T)


def test_action_activation_ramps():
    m = small_manager(T=2.0)
    assert m.task_activations(0.0) == {"ee_position": 0.0, "a": 0.0, "b": 0.0}
    m.set_action("one", 10.0)
    assert m.task_activations(10.0)["a"] == 0.0
    assert m.task_activations(11.0)["a"] == pytest.approx(0.5)
    assert m.task_activations(12.0) == {"ee_position": 1.0, "a": 1.0, "b": 0.0}
    m.set_action("two", 20.0)
    mid = m.task_activations(21.0)
    assert mid["ee_position"] == 1.0  # in both actions: never dips
    assert mid["a"] == pytest.approx(0.5) and mid["b"] == pytest.approx(0.5)
    assert m.task_activations(30.0) == {"ee_position": 1.0, "a": 0.0, "b": 1.0}
    ts = np.linspace(19.0, 23.0, 401)
    a = np.array([m.task_activations(t)["b"] for t in ts])
    assert np.all(np.diff(a) >= 0) and np.max(np.diff(a)) < 0.02  # monotone, smooth


def test_action_change_in_mid_transition_is_continuous():
    m = small_manager(T=2.0)
    m.set_action("one", 0.0)
    before = m.task_activations(0.7)
    m.set_action("two", 0.7)
    after = m.task_activations(0.7)
    assert before == pytest.approx(after)
    assert m.task_activations(2.7) == {"ee_position": 1.0, "a": 0.0, "b": 1.0}


def test_levels_leave_out_what_is_not_in_the_action(model):
    m = small_manager()
    kin = model.kinematics(model.configuration(Q_ARM_GRASP, np.eye(4)))
    ctx = TaskContext(T_world_grasp=kin.T("ee"))
    assert m.evaluate(kin, ctx, 0.0) == []
    m.set_action("one", -5.0)
    levels = m.evaluate(kin, ctx, 0.0)
    assert [tuple(o.name for o in lv.outputs) for lv in levels] == [("ee_position",), ("a",)]
    m.set_action("two", 0.0)
    levels = m.evaluate(kin, ctx, 1.0)  # mid-transition: both shapes, stacked in one level
    assert [o.name for o in levels[1].outputs] == ["a", "b"]
    J, a, xdot = levels[1].as_tpik()
    assert J.shape == (14, 13) and xdot.shape == (14,)
    np.testing.assert_allclose(a, 0.5)


def test_configuration_errors():
    with pytest.raises(ConfigError, match="unknown action 'three'"):
        small_manager().set_action("three", 0.0)
    with pytest.raises(ConfigError, match="repeated"):
        ActionManager([[ArmShapeTask(np.zeros(7))], [ArmShapeTask(np.ones(7))]], [])
    with pytest.raises(ConfigError, match="not in the hierarchy"):
        ActionManager([[ArmShapeTask(np.zeros(7))]], [Action.of("x", "arm_shape", "nope")])
    with pytest.raises(ConfigError, match="transition_time"):
        small_manager(T=0.0)


def test_maris_actions_are_the_paper_lists(model):
    m = maris_actions(model)
    order = [t.name for level in m.levels for t in level]
    grasp_order = [n for n in order if n in GRASP.tasks]
    assert grasp_order == [
        "joint_limits",
        "manipulability",
        "occlusion",
        "camera_centering",
        "ee_position",
        "ee_orientation",
        "arm_shape",
    ]
    assert {
        "vehicle_position",
        "vehicle_heading",
        "altitude",
        "horizontal_attitude",
    } <= SURVEY.tasks
    assert "vehicle_motion" in TRANSPORT.tasks


@pytest.mark.parametrize(("first", "second"), [("survey", "grasp"), ("grasp", "transport")])
def test_velocity_output_continuous_through_an_action_change(model, first, second):
    """References at a fixed state, sampled across the change: no jump, smaller steps shrink it."""
    actions = maris_actions(model, transition_time=1.0)
    kcl = KinematicControl(model, actions)
    T_grasp = model.kinematics(model.configuration(Q_ARM_GRASP, np.eye(4))).T("ee")
    c = model.configuration(0.5 * (Q_ARM_STOW + Q_ARM_GRASP), make_T(rot_z(0.2), [-0.3, 0.2, -0.1]))
    ctx = TaskContext(
        v_measured=np.array([0.02, -0.01, 0.0, 0.01, -0.01, 0.02]),
        T_world_grasp=T_grasp,
        p_world_target=T_grasp[:3, 3],
        p_world_vehicle_goal=np.array([0.5, 0.0, 0.0]),
        heading_goal=0.5,
        floor_z=2.5,
    )
    kin = model.kinematics(c)
    actions.set_action(first, -10.0)

    def references(t):
        levels = actions.evaluate(kin, ctx, t)
        return np.concatenate(
            [kcl.tpik_vehicle(kin, ctx, levels)[7:], kcl.tpik_arm(kin, ctx, levels)[:7]]
        )

    before = references(0.0)
    actions.set_action(second, 0.0)
    np.testing.assert_allclose(references(0.0), before, atol=1e-12)  # nothing happens at once

    def max_jump(steps):
        ys = np.array([references(t) for t in np.linspace(0.0, 1.0, steps + 1)])
        return np.abs(np.diff(ys, axis=0)).max()

    total = np.abs(references(1.0) - before).max()
    coarse, fine = max_jump(100), max_jump(400)
    assert total > 0.02  # the actions really differ
    assert fine < 0.5 * coarse  # continuous: the jumps shrink with the step
    assert fine < 0.05 * total
