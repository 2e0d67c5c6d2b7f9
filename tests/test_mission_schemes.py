"""The control schemes of `pipevision.mission.schemes`, each in a short closed-loop trial.

Truth perception at 162x120 (scale 0.125) from over the pipe (conftest.OVER_PIPE); each test
steps the trial only as far as its scheme's defining property needs.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import OVER_PIPE

from pipevision.control.maris import Q_ARM_STOW
from pipevision.errors import ConfigError
from pipevision.mission.loop import Trial
from pipevision.mission.schemes import SCHEMES, station_goal
from pipevision.mission.trial import TrialConfig
from pipevision.runs.campaign_table import summary_table
from pipevision.transforms import make_T, rot_z


def _trial(scheme: str, seed: int = 2) -> Trial:
    return Trial(OVER_PIPE, TrialConfig(seed=seed, image_scale=0.125, scheme=scheme))


def test_unknown_scheme_named():
    with pytest.raises(ConfigError, match="unknown control scheme 'pandora'.*sequential"):
        TrialConfig(scheme="pandora")


def test_station_goal_puts_the_ee_on_the_goal():
    rng = np.random.default_rng(0)
    T_v_ee = make_T(rot_z(0.3) @ rot_z(0.0), rng.standard_normal(3))
    T_goal = make_T(rot_z(1.2), [1.0, -2.0, 3.9]) @ T_v_ee
    p, yaw = station_goal(T_goal, T_v_ee)
    assert yaw == pytest.approx(1.2)
    np.testing.assert_allclose(make_T(rot_z(yaw), p) @ T_v_ee, T_goal, atol=1e-12)


@pytest.mark.slow  # about 12 s of CPU
def test_sequential_arm_waits_for_the_vehicle_on_station():
    trial = _trial("sequential")
    q_station = []
    while trial.sup.phase in ("survey", "station") and trial.k < 1500:
        trial.step()
        if trial.sup.phase == "station":
            q_station.append(trial.plant.arm.q.copy())
    assert trial.sup.phase == "approach", trial.sup.reason
    assert len(q_station) > 50  # the vehicle had to travel to its station
    # the arm held its stowed shape while the vehicle moved (no coordinated motion) ...
    assert np.max(np.abs(np.array(q_station) - Q_ARM_STOW)) < 0.02
    p_station = trial._hold[0].copy()
    for _ in range(150):
        trial.step()
    # ... and then moved alone, the vehicle keeping its station
    assert np.max(np.abs(trial.plant.arm.q - Q_ARM_STOW)) > 0.2
    assert np.linalg.norm(trial.plant.vehicle.p_ned - p_station) < 0.1


def test_no_activations_is_the_original_framework():
    trial = _trial("no_activations")
    names = [[t.name for t in lv] for lv in trial.actions.levels]
    assert names[:2] == [["ee_position"], ["ee_orientation"]]  # the ee task on top
    assert names[2] == ["joint_limits"]  # the safety tasks below it
    seen: list[np.ndarray] = []
    evaluate = trial.actions.evaluate

    def spy(*args):
        levels = evaluate(*args)
        seen.extend(lv.a for lv in levels)
        return levels

    trial.actions.evaluate = spy  # type: ignore[method-assign]
    for _ in range(200):
        trial.step()
    a = np.concatenate(seen)
    assert a.size > 1000 and np.all((a == 0.0) | (a == 1.0))
    assert trial.actions.task_activations(trial.k * 0.02 + 0.01)["ee_position"] == 1.0


def test_single_tpik_solves_once_per_step():
    trial = _trial("single_tpik")
    for _ in range(60):
        trial.step()
    assert trial.kcl.n_solves == trial.k  # icat: TPIK 2 every step plus TPIK 1 every 5th
    out = trial.kcl._last
    np.testing.assert_array_equal(out.rho_arm, out.rho_vehicle)  # both from the one TPIK
    icat = _trial("icat")
    for _ in range(60):
        icat.step()
    assert icat.kcl.n_solves == 60 + 12


def test_every_row_names_its_scheme():
    trial = _trial("single_tpik")
    for _ in range(5):
        trial.step()
    r = trial.metrics.result("c", 2, trial.sup, 0.0, 0.0, "", "single_tpik")
    assert r.scheme == "single_tpik" and "[single_tpik]" in r.summary()
    table = summary_table([r], ["c"], SCHEMES)
    assert "| c | single_tpik | 1 | 0 |" in table and "| c | sequential | 0 | 0 |" in table
