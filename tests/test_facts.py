"""One home for every fact: derived defaults equal their source and follow it when it changes."""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np
import pytest

import pipevision.control.dcl as dcl_module
import pipevision.sim.plant.navigation as nav_module
from pipevision.control.dcl import VehicleDCLConfig, thrust_limits
from pipevision.mission.trial import ScenarioRanges
from pipevision.pipe_spec import PIPE_LENGTH_M, PIPE_RADIUS_M
from pipevision.sim.plant.navigation import NavigationConfig
from pipevision.sim.plant.sensors import SensorSuiteConfig
from pipevision.sim.render.scenario import ScenarioConfig
from pipevision.sim.render.scene import Floor, Pipe
from pipevision.vehicle_params import ThrusterParams, VehicleParams
from pipevision.vision.pipeline import PipelineConfig
from pipevision.vision.pose.pipe_frame import PipeFrameConfig


def test_navigation_defaults_are_the_default_vehicle_and_sensors():
    v, s, c = VehicleParams(), SensorSuiteConfig(), NavigationConfig()
    m = v.mass_kg
    # M_RB + M_A of the linear DOFs, written out from the source fields
    assert c.mass_diag == tuple(m + a for a in v.added_mass[:3]) == (567.0, 662.0, 1186.0)
    assert c.linear_damping == v.linear_damping[:3]
    assert c.quadratic_damping == v.quadratic_damping[:3]
    assert c.net_weight_N == pytest.approx(m * v.gravity_m_s2 * (1.0 - v.buoyancy_ratio))
    assert c.dvl_std_m_s == s.dvl.noise_std_m_s
    assert c.gyro_std_rad_s == s.gyro.noise_std_rad_s
    assert c.ahrs_std_rad == s.ahrs.noise_std_rad
    assert c.depth_std_m == s.depth.noise_std_m
    assert c == NavigationConfig.for_plant(v, s)


def test_vehicle_dcl_defaults_are_the_default_vehicle_and_thrusters():
    v, c = VehicleParams(), VehicleDCLConfig()
    M = [v.mass_kg] * 3 + list(v.inertia_kg_m2)
    M = [a + b for a, b in zip(M, v.added_mass, strict=True)]
    bw = [1.0, 1.0, 1.0, 0.0, 0.0, 1.5]  # roll and pitch passive
    np.testing.assert_allclose(c.kp, [m * b for m, b in zip(M, bw, strict=True)])
    np.testing.assert_allclose(c.ki, [m * b * b / 2 for m, b in zip(M, bw, strict=True)])
    assert c.ff_linear_damping == v.linear_damping
    assert c.ff_quadratic_damping == v.quadratic_damping
    assert c.ff_net_weight_N == pytest.approx(v.weight_N - v.buoyancy_N)
    assert c == VehicleDCLConfig.for_vehicle(v)


def test_tau_max_is_what_the_thrusters_give_through_the_allocation():
    t = ThrusterParams()
    f = t.max_thrust_N
    # by hand: four horizontal thrusters at 45 deg give 4 f cos45 in surge and sway, and
    # 4 f (0.45 + 0.30) cos45 about z; four vertical ones 4 f in heave; rounded down to 10
    by_hand = (4 * f * math.sqrt(0.5), 4 * f * math.sqrt(0.5), 4 * f, 0, 0, 3 * f * math.sqrt(0.5))
    expected = tuple(10.0 * math.floor(x / 10.0) for x in by_hand)
    assert thrust_limits(t) == expected == (280.0, 280.0, 400.0, 0.0, 0.0, 210.0)
    assert VehicleDCLConfig().tau_max == expected
    weaker = ThrusterParams(max_thrust_N=50.0, max_reverse_thrust_N=50.0)
    assert thrust_limits(weaker) == (140.0, 140.0, 200.0, 0.0, 0.0, 100.0)
    assert VehicleDCLConfig.for_vehicle(VehicleParams(), thrusters=weaker).tau_max[2] == 200.0


def test_changing_the_vehicle_changes_the_derived_defaults(monkeypatch):
    heavy = functools.partial(VehicleParams, mass_kg=500.0, quadratic_damping=(1.0,) * 6)
    monkeypatch.setattr(nav_module, "VehicleParams", heavy)
    monkeypatch.setattr(dcl_module, "VehicleParams", heavy)
    nav, dcl = NavigationConfig(), VehicleDCLConfig()
    assert nav.mass_diag == (667.0, 762.0, 1286.0)
    assert nav.quadratic_damping == (1.0, 1.0, 1.0)
    assert nav.net_weight_N == pytest.approx(-500.0 * 9.81 * 0.005)
    assert dcl.kp[:3] == (667.0, 762.0, 1286.0)
    assert dcl.ff_quadratic_damping == (1.0,) * 6


def test_changing_the_thrusters_changes_tau_max(monkeypatch):
    weak = functools.partial(ThrusterParams, max_thrust_N=50.0, max_reverse_thrust_N=50.0)
    monkeypatch.setattr(dcl_module, "ThrusterParams", weak)
    assert VehicleDCLConfig().tau_max == (140.0, 140.0, 200.0, 0.0, 0.0, 100.0)


def _default(cls: type, name: str) -> object:
    return {f.name: f.default for f in dataclasses.fields(cls)}[name]


def test_the_pipe_is_defined_once():
    assert PIPE_RADIUS_M == 0.05 and PIPE_LENGTH_M == 1.0
    assert PipelineConfig().radius_m == PIPE_RADIUS_M
    assert PipeFrameConfig().length_m == PIPE_LENGTH_M
    assert _default(Pipe, "radius_m") == PIPE_RADIUS_M
    assert (ScenarioConfig().pipe_radius_m, ScenarioConfig().pipe_length_m) == (0.05, 1.0)
    assert (ScenarioRanges().pipe_radius_m, ScenarioRanges().pipe_length_m) == (0.05, 1.0)
    pipe = Pipe.lying_on_floor((0.0, 0.0), 0.0, Floor())
    assert pipe.radius_m == PIPE_RADIUS_M and pipe.length_m == pytest.approx(PIPE_LENGTH_M)
