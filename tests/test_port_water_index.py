"""The flat-port fit against ports it does not assume: another water, glass and thickness.

The in-water corners are exact projections through a true rig (calib/sim_port at quarter
resolution with other port constants; its ray model is checked against an independent tracer in
tests/test_port_reference.py). The pose check is ray-level: the limbs of a pipe at 1-3 m are
found exactly through the TRUE model (the pixels where the water ray touches the cylinder), then
back-projected through the FITTED model and fitted by `fit_axis_to_rays` (known radius).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from conftest import REPO

from pipevision.calib_files.housing import load_housing
from pipevision.calibration.board_images import SyntheticSetConfig
from pipevision.calibration.corners import Board
from pipevision.calibration.flat_port import PortConfig, calibrate_flat_ports
from pipevision.calibration.port_views import port_board_views, port_corners
from pipevision.housing import RefractiveCamera, RefractiveRig
from pipevision.vision.pose.cylinder_rays import fit_axis_to_rays

BOARD = Board(9, 6, 0.04)
RADIUS = 0.05


def _rig(**port):
    base = load_housing(REPO / "calib" / "sim_port").scaled(0.25)  # 323x241
    cams = [
        RefractiveCamera(c.lens, dataclasses.replace(c.port, **port))
        for c in (base.left, base.right)
    ]
    return RefractiveRig(cams[0], cams[1], base.T_right_left)


def _calibrate(truth, cfg, noise_px=0.0, seed=0):
    sc = SyntheticSetConfig(range_m=(0.7, 2.0), margin=0.02)
    rng = np.random.default_rng(seed)
    Ts = port_board_views(truth, sc, 10, rng)
    uv_l, uv_r = port_corners(truth, Ts, sc)
    uv_l = uv_l + rng.normal(0, noise_px, uv_l.shape)
    uv_r = uv_r + rng.normal(0, noise_px, uv_r.shape)
    lens = truth.lens_rig()
    return calibrate_flat_ports(uv_l, uv_r, BOARD, Ts, truth.T_right_left, lens, lens, cfg)


def _limb_pixels(cam, T, c, u, stations):
    """Exact limb pixels (k, 2) of the cylinder (c, u, RADIUS) in `cam` seen by `cam` at T."""
    c, u = T[:3, :3] @ c + T[:3, 3], T[:3, :3] @ u
    e1 = np.cross(u, [0.0, 0.0, 1.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(u, e1)

    def tangency(s, phi):  # (water ray . surface normal) at the point (s, phi)
        nrm = np.cos(phi)[:, None] * e1 + np.sin(phi)[:, None] * e2
        X = c + s[:, None] * u + RADIUS * nrm
        w = cam.air_to_water(cam.air_directions(X))[1]
        return np.sum(w * nrm, axis=1), X

    phi = np.linspace(0.0, 2 * np.pi, 361)
    S, PHI = np.meshgrid(stations, phi, indexing="ij")
    f = tangency(S.ravel(), PHI.ravel())[0].reshape(S.shape)
    i, j = np.nonzero(np.sign(f[:, :-1]) != np.sign(f[:, 1:]))
    s, lo, hi, f_lo = stations[i], phi[j], phi[j + 1], f[i, j]
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        fm = tangency(s, mid)[0]
        same = np.sign(fm) == np.sign(f_lo)
        lo, f_lo, hi = np.where(same, mid, lo), np.where(same, fm, f_lo), np.where(same, hi, mid)
    uv = cam.project(tangency(s, 0.5 * (lo + hi))[1])
    inside = (uv[:, 0] > 0) & (uv[:, 0] < cam.width - 1) & (uv[:, 1] > 0)
    return uv[inside & (uv[:, 1] < cam.height - 1)]


def _pose_errors(truth, est, n=8, seed=1):
    """(n, 2) axis distance from the true centre [m] and angle [deg] of pipes at 1-3 m."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        c = np.array([*rng.uniform(-0.15, 0.15, 2), 1.0])
        c *= rng.uniform(1.0, 3.0) / np.linalg.norm(c)
        u = np.array([np.cos(a := rng.uniform(0, np.pi)), rng.uniform(-0.3, 0.3), np.sin(a) * 0.4])
        u /= np.linalg.norm(u)
        origins, dirs, ids = [], [], []
        for k, (t_cam, e_cam, T) in enumerate(
            ((truth.left, est.left, np.eye(4)), (truth.right, est.right, truth.T_right_left))
        ):
            o, d = e_cam.water_rays(_limb_pixels(t_cam, T, c, u, np.linspace(-0.3, 0.3, 9)))
            if k == 1:
                T_lr = est.T_left_right
                o, d = o @ T_lr[:3, :3].T + T_lr[:3, 3], d @ T_lr[:3, :3].T
            origins.append(o)
            dirs.append(d)
            ids.append(np.full(len(o), k))
        ax = fit_axis_to_rays(np.vstack(origins), np.vstack(dirs), RADIUS, c + 0.005, u,
                              cameras=np.concatenate(ids), reference=c, robust="none")  # fmt: skip
        assert ax is not None
        w = c - ax.point
        out.append((np.linalg.norm(w - (w @ ax.direction) * ax.direction),
                    np.degrees(np.arccos(min(1.0, abs(ax.direction @ u))))))  # fmt: skip
    return np.array(out)


def test_the_exact_model_gives_the_exact_pose():
    truth = _rig()
    err = _pose_errors(truth, truth)
    assert err[:, 0].max() < 1e-5 and err[:, 1].max() < 1e-3


@pytest.mark.parametrize("n_water", [1.333, 1.34])
def test_water_index_is_estimated_and_the_pose_bias_goes(n_water):
    truth = _rig(n_water=n_water)
    held = _calibrate(truth, PortConfig())  # 1.335 assumed: d0 moves, the pose is biased
    fit = _calibrate(truth, PortConfig(n_water=None))
    assert held.n_water_sigma is None and held.housing.left.port.n_water == 1.335
    assert abs(fit.housing.left.port.n_water - n_water) < 1e-6
    assert fit.housing.right.port.n_water == fit.housing.left.port.n_water
    assert fit.rms_px < 1e-4 < held.rms_px
    for e, t in ((fit.housing.left, truth.left), (fit.housing.right, truth.right)):
        assert abs(e.port.d0_m - t.port.d0_m) < 1e-5
    e_held, e_fit = _pose_errors(truth, held.housing), _pose_errors(truth, fit.housing)
    assert np.median(e_held[:, 0]) > 0.001  # the cause of the constant offset: > 1 mm
    assert e_fit[:, 0].max() < 1e-4 and e_fit[:, 1].max() < 0.01


def test_water_index_from_noisy_corners_within_its_sigma():
    truth = _rig(n_water=1.338)
    fit = _calibrate(truth, PortConfig(n_water=None), noise_px=0.05, seed=3)
    assert fit.n_water_sigma is not None and 0 < fit.n_water_sigma < 0.003
    assert abs(fit.housing.left.port.n_water - 1.338) < 4 * fit.n_water_sigma
    assert np.median(_pose_errors(truth, fit.housing)[:, 0]) < 0.005


@pytest.mark.parametrize(
    "port", [{"thickness_m": 0.005, "n_glass": 1.47}, {"thickness_m": 0.02, "n_glass": 1.52}]
)
def test_other_glass_given_right_is_exact_and_given_wrong_hardly_matters(port):
    truth = _rig(**port)
    right = _calibrate(truth, PortConfig(**port))
    wrong = _calibrate(truth, PortConfig())  # 10 mm of 1.49 assumed
    for e, t in ((right.housing.left, truth.left), (right.housing.right, truth.right)):
        assert abs(e.port.d0_m - t.port.d0_m) < 1e-5
    assert _pose_errors(truth, right.housing)[:, 0].max() < 1e-4
    e = _pose_errors(truth, wrong.housing)
    assert e[:, 0].max() < 0.002 and e[:, 1].max() < 0.05  # absorbed by d0: < 2 mm
