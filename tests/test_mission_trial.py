"""Integration test: one short closed-loop grasp trial at low resolution, with a recording."""

from __future__ import annotations

import numpy as np
from conftest import OVER_PIPE

from pipevision.io.rerun.view import verify_recording
from pipevision.mission.loop import Trial
from pipevision.mission.recording import TrialRecorder
from pipevision.mission.trial import TrialConfig


def test_short_trial_grasps_the_pipe_and_records_it(tmp_path):
    config = TrialConfig(seed=2, image_scale=0.125, lift_m=0.5)
    trial = Trial(OVER_PIPE, config, recorder=TrialRecorder(tmp_path / "t.rrd"))
    r = trial.run()
    assert r.success, r.summary()
    assert r.t_detected_s < r.t_close_s < r.t_grasped_s < r.t_end_s
    assert r.ee_error_m < 0.03  # true ee-to-axis distance when the fingers closed
    assert r.ee_error_final_m < 0.03  # the pipe came along with the gripper
    assert r.detection_rate > 0.5 and r.n_pairs > 50
    assert trial.plant.gripper.in_contact
    depth_rise = trial._z_lift - trial.plant.vehicle.p_ned[2]  # since the grasp
    assert depth_rise > 0.4  # the vehicle lifted the pipe off its supports
    q_t = np.array(trial.sup.sup.q_transport)
    assert np.max(np.abs(trial.plant.arm.q - q_t)) < config.transport_tolerance_rad
    assert (tmp_path / "t.rrd").stat().st_size > 20_000
    ok, text = verify_recording(tmp_path / "t.rrd")
    assert ok, text
