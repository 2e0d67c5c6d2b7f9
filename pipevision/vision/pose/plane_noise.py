"""Each fitted image line's own uncertainty, and that of its back-projected plane's normal.

A limb or terminal line is a robust (Tukey) fit to n edge samples, one per profile. Its noise:

- the scale s [px] of one sample's distance from the line: the residuals' MAD (1.4826 median
  |r|, times sqrt(n / (n - 2)) for the two fitted parameters) when the line keeps its points,
  else its RMS; floored by the 8-bit quantisation of the edge's own slope (1 / sqrt(12) grey
  level over the line's contrast [grey level / px]), the one floor the physics gives;
- the number of independent samples n_eff = min(n, 1 + span / ell): samples closer than the
  correlation length ell [px] share their noise (the profiles read the image bilinearly and
  the blur spreads an edge over ~sqrt(2 pi) sigma_b); ell = max(`corr_px`, sqrt(2 pi)
  `blur_sigma_px`);
- the line's offset at the samples' centroid, variance s^2 / n_eff, and its angle, variance
  s^2 / (n_eff / n sum (t_i - t_mean)^2) (t along the line), uncorrelated with the offset;
- a bias that does not average down (the blurred edge of a shaded cylinder is not a symmetric
  step: its gradient peak moves with the shading, which varies slowly along the pipe): a
  common offset of sigma `bias_factor` s and a tilt that moves the span's ends (length l) by
  +-`tilt_bias_factor` s, adding (bias_factor s)^2 to the offset's variance and
  (2 tilt_bias_factor s / l)^2 to the angle's. The factors are empirical
  (tools/bench_consistency.py, docs/pose.md). A bias measured elsewhere, `bias_scale_px`
  (the limbs' common bias that the free-radius fit sees, `pipeline`), replaces s as these
  terms' scale when it is beyond the 2-sigma point of their prediction, 2 bias_factor s: the
  lamps' shading biases an edge far more than its scatter tells.

The plane [n; d] of a line l through the camera has n = K^T l / |K^T l|, so a line change dl
moves it by dn = (I - n n^T) K^T dl / |K^T l|; `plane_normal_cov` gives that (3, 3) covariance
(rank 2) in `cam`, which `cylinder.fit_axis` (`normal_covs`) and `pipe_frame.end_point`
(`normal_cov`) take in place of an isotropic sigma.

A pair's 8 lines (4 limbs, ~4 terminals) pay this on every tracked frame: the residual sums
and the covariance's 3x3 algebra run compiled (`_fit_sums`, `_normal_cov`, ~0.1 ms -> ~5 us
per line); `normal_jacobian` and `line_covariance` are the same algebra in numpy, which
tests/test_plane_noise.py checks against finite differences and the compiled form against.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from pipevision.vision.edges.types import Line2D

_MAD = 1.4826  # MAD -> sigma of a Gaussian
_QUANT = 1.0 / math.sqrt(12.0)  # quantisation's sigma [grey level]
_BIAS_GATE = 2.0  # a measured bias beyond this many of the predicted sigmas replaces it


@dataclass(frozen=True)
class LineNoise:
    """One line's noise, from its own fit (module docstring); pixels of the camera's K."""

    sigma_px: float  # robust scale of one sample's residual [px]
    n_points: int  # samples the fit kept
    n_eff: float  # independent samples among them
    centroid: np.ndarray  # (2,) the samples' centroid on the line [px]
    sigma_offset_px: float  # the line's offset at the centroid [px]
    sigma_angle_rad: float  # the line's angle [rad]


def line_noise(
    line: Line2D,
    *,
    corr_px: float = 2.0,
    blur_sigma_px: float = 0.0,
    floor_px: float = 0.0,
    bias_factor: float = 0.0,
    tilt_bias_factor: float = 0.0,
    bias_scale_px: float = 0.0,
) -> LineNoise:
    """The line's noise from its kept samples' residuals (or RMS and extent without them).

    Args:
        line: the fitted line (`Line2D`, undistorted pixels).
        corr_px: correlation length of the sample noise along the line [px].
        blur_sigma_px: the image's blur (Gaussian sigma) [px]; ell >= sqrt(2 pi) sigma_b.
        floor_px: a lower bound on the per-sample scale [px] (besides the quantisation's).
        bias_factor: the common offset's sigma, in s (module docstring).
        tilt_bias_factor: the span's ends' sigma from a tilt, in s.
        bias_scale_px: a measured bias [px]: the bias terms' scale when it is beyond their
            prediction (module docstring).
    """
    params = noise_params(
        corr_px, blur_sigma_px, floor_px, bias_factor, tilt_bias_factor, bias_scale_px
    )
    return line_noise_of(line, params)


def line_noise_of(line: Line2D, params: np.ndarray) -> LineNoise:
    """`line_noise` with its settings as `noise_params` gives them (as `line_plane_cov`)."""
    s, n, n_eff, cu, cv, sigma_offset, sigma_angle = _noise_terms(*_line_args(line), params)
    return LineNoise(
        sigma_px=s,
        n_points=n,
        n_eff=n_eff,
        centroid=np.array((cu, cv)),
        sigma_offset_px=sigma_offset,
        sigma_angle_rad=sigma_angle,
    )


def line_plane_cov(
    line: Line2D, K: np.ndarray, params: np.ndarray, R_cam_camX: np.ndarray | None = None
) -> np.ndarray:
    """`plane_normal_cov(line.line, K, line_noise(line, ...), R)` in one compiled call.

    `params`: (corr_px, blur_sigma_px, floor_px, bias_factor, tilt_bias_factor, bias_scale_px) of
    `line_noise`, a float array (`noise_params`). A tracked pair's 8 lines pay this each frame.
    """
    R = _EYE if R_cam_camX is None else np.ascontiguousarray(R_cam_camX, dtype=float)
    return _line_plane_cov(*_line_args(line), params, np.ascontiguousarray(K, dtype=float), R)


def noise_params(
    corr_px: float = 2.0,
    blur_sigma_px: float = 0.0,
    floor_px: float = 0.0,
    bias_factor: float = 0.0,
    tilt_bias_factor: float = 0.0,
    bias_scale_px: float = 0.0,
) -> np.ndarray:
    """The (6,) settings of `line_noise` as `line_plane_cov` takes them."""
    return np.array(
        (corr_px, blur_sigma_px, floor_px, bias_factor, tilt_bias_factor, bias_scale_px), float
    )


_NO_POINTS = np.zeros((0, 2))


def _line_args(line: Line2D) -> tuple[np.ndarray, np.ndarray, int, float, np.ndarray, float]:
    """The fields of `line` the kernels read, as arrays of one compiled signature."""
    pts = _NO_POINTS if line.points is None else np.ascontiguousarray(line.points, dtype=float)
    return (
        pts,
        np.ascontiguousarray(line.line, dtype=float),
        int(line.n_points),
        float(line.rms_px),
        np.ascontiguousarray(line.endpoints, dtype=float),
        float(line.contrast),
    )


def line_covariance(line: np.ndarray, noise: LineNoise) -> np.ndarray:
    """(3, 3) covariance of the line (a, b, c) (a^2 + b^2 = 1) from its offset and angle noise.

    An offset delta along the normal m = (a, b) changes c by -delta; a turn phi about the
    centroid x_c changes (a, b, c) by phi (-b, a, b u_c - a v_c).
    """
    a, b = np.asarray(line, float)[:2] / np.hypot(line[0], line[1])
    uc, vc = noise.centroid
    j_off = np.array([0.0, 0.0, -1.0])
    j_ang = np.array([-b, a, b * uc - a * vc])
    return noise.sigma_offset_px**2 * np.outer(j_off, j_off) + noise.sigma_angle_rad**2 * np.outer(
        j_ang, j_ang
    )


def normal_jacobian(line: np.ndarray, K: np.ndarray) -> np.ndarray:
    """(3, 3) Jacobian of the plane normal n = K^T l / |K^T l| w.r.t. the line l."""
    n_raw = np.asarray(K, float).T @ np.asarray(line, float)
    norm = float(np.linalg.norm(n_raw))
    n = n_raw / norm
    return (np.eye(3) - np.outer(n, n)) @ np.asarray(K, float).T / norm


def plane_normal_cov(
    line: np.ndarray, K: np.ndarray, noise: LineNoise, R_cam_camX: np.ndarray | None = None
) -> np.ndarray:
    """(3, 3) covariance [rad^2] of the line's plane normal, in `cam` (rank 2, _|_ n).

    Args:
        line: (3,) the line in camera X's undistorted pixels.
        K: (3, 3) camera X's intrinsic matrix.
        noise: the line's `LineNoise`.
        R_cam_camX: (3, 3) camera X's orientation in `cam` (None: the left camera).
    """
    R = _EYE if R_cam_camX is None else np.ascontiguousarray(R_cam_camX, dtype=float)
    uc, vc = noise.centroid
    return _normal_cov(
        np.ascontiguousarray(line, dtype=float), np.ascontiguousarray(K, dtype=float), R,
        noise.sigma_offset_px**2, noise.sigma_angle_rad**2, float(uc), float(vc),
    )  # fmt: skip


_EYE = np.eye(3)


@njit(cache=True, nogil=True)
def _fit_sums(pts: np.ndarray, a: float, b: float, c: float) -> tuple[float, float, float, float]:
    """(median |r|, sum (t - t_mean)^2, the centroid's foot on the line u, v) of samples.

    The line (a, b, c) is normalised here (a^2 + b^2 = 1).
    """
    h = np.sqrt(a * a + b * b)
    a, b, c = a / h, b / h, c / h
    n = pts.shape[0]
    r = np.empty(n)
    t = np.empty(n)
    su = sv = 0.0
    for i in range(n):
        u, v = pts[i, 0], pts[i, 1]
        r[i] = abs(a * u + b * v + c)
        t[i] = -b * u + a * v
        su += u
        sv += v
    t_mean = t.sum() / n
    stt = 0.0
    for i in range(n):
        stt += (t[i] - t_mean) ** 2
    cu, cv = su / n, sv / n
    off = a * cu + b * cv + c  # the centroid's signed distance from the line
    return np.median(r), stt, cu - off * a, cv - off * b


@njit(cache=True, nogil=True)
def _normal_cov(
    line: np.ndarray, K: np.ndarray, R: np.ndarray, var_off: float, var_ang: float,
    uc: float, vc: float,
) -> np.ndarray:  # fmt: skip
    """R G C_l G^T R^T of `plane_normal_cov` (G: `normal_jacobian`, C_l: `line_covariance`)."""
    n_raw = K.T @ line
    norm = np.sqrt(n_raw @ n_raw)
    n = n_raw / norm
    h = np.hypot(line[0], line[1])
    a, b = line[0] / h, line[1] / h
    j_off = np.array([0.0, 0.0, -1.0])
    j_ang = np.array([-b, a, b * uc - a * vc])
    cov = np.zeros((3, 3))
    for j, var in ((j_off, var_off), (j_ang, var_ang)):
        k = K.T @ j
        g = np.sqrt(var) * (R @ ((k - n * (n @ k)) / norm))  # sigma G j
        for p in range(3):
            for q in range(3):
                cov[p, q] += g[p] * g[q]  # (symmetric to the last bit)
    return cov


@njit(cache=True, nogil=True)
def _noise_terms(
    pts: np.ndarray, line: np.ndarray, n_points: int, rms_px: float, ends: np.ndarray,
    contrast: float, params: np.ndarray,
) -> tuple[float, int, float, float, float, float, float]:  # fmt: skip
    """(s, n, n_eff, u_c, v_c, sigma_offset, sigma_angle) of `line_noise`."""
    corr_px, blur_sigma_px, floor_px, bias_factor, tilt_bias_factor, bias_scale_px = params
    if pts.shape[0] >= 3:
        n = pts.shape[0]
        med, stt, cu, cv = _fit_sums(pts, line[0], line[1], line[2])
        s = _MAD * med * math.sqrt(n / (n - 2))
    else:
        n = max(n_points, 3)
        s = rms_px * math.sqrt(n / (n - 2))
        du, dv = ends[1, 0] - ends[0, 0], ends[1, 1] - ends[0, 1]
        stt = n * (du * du + dv * dv) / 12.0
        cu, cv = 0.5 * (ends[0, 0] + ends[1, 0]), 0.5 * (ends[0, 1] + ends[1, 1])
    span = math.sqrt(12.0 * stt / n)  # the extent of uniformly spread samples with this spread
    quant = _QUANT / max(contrast, 1e-6)
    s = max(max(s, quant), max(floor_px, 1e-6))
    ell = max(max(corr_px, math.sqrt(2.0 * math.pi) * blur_sigma_px), 1e-9)
    n_eff = min(float(n), 1.0 + span / ell)
    scale = bias_scale_px if bias_scale_px > _BIAS_GATE * bias_factor * s else s
    bias, tilt = bias_factor * scale, 2.0 * tilt_bias_factor * scale / max(span, 1.0)
    sigma_offset = math.sqrt(s**2 / n_eff + bias**2)
    sigma_angle = math.sqrt(s**2 / max(n_eff / n * stt, 1e-12) + tilt**2)
    return s, n, n_eff, cu, cv, sigma_offset, sigma_angle


@njit(cache=True, nogil=True)
def _line_plane_cov(
    pts: np.ndarray, line: np.ndarray, n_points: int, rms_px: float, ends: np.ndarray,
    contrast: float, params: np.ndarray, K: np.ndarray, R: np.ndarray,
) -> np.ndarray:  # fmt: skip
    """`_normal_cov` of the line's `_noise_terms`."""
    terms = _noise_terms(pts, line, n_points, rms_px, ends, contrast, params)
    _, _, _, cu, cv, s_off, s_ang = terms
    return _normal_cov(line, K, R, s_off**2, s_ang**2, cu, cv)
