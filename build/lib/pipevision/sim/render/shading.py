"""Per-ray shading kernel: albedo, Lambertian light, water attenuation and veiling light.

One fused numba loop over the rays, because numpy spends its time in temporaries here: the
renderer shades 2.5 million rays per full-resolution pair.

For each ray with hit distance t (in units of its direction d, so the range is t |d|):
    J = albedo * E,    E = ambient (0.55 + 0.45 up.n) + sun max(0, -n.L) lit_0
                         + sum_l I_l beam_l(theta) max(0, n.l_l) lit_l exp(-beta_D d_l) / d_l^2
    I = J exp(-beta_D r) + B_inf (1 - exp(-beta_B r))      (B_inf alone for rays that miss)
A glossy pipe (`materials.PipeMaterial.specular` > 0) reflects each directional light (sun,
lamps) in a normalised Blinn-Phong lobe with Schlick's Fresnel term, its diffuse part scaled by
(1 - F0):  J += E_l F(l.h) (s + 8) / 8 max(0, n.h)^s,  h the unit half-vector of l and the view.
The sand ripples of a "ripples" floor bend its normal (`textures.ripple_normal`).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from pipevision.sim.render.scene import Scene
from pipevision.sim.render.textures import board_albedo, floor_albedo, pipe_albedo, ripple_normal
from pipevision.sim.render.truth import LABEL_BOARD, LABEL_FLOOR, LABEL_PIPE, LABEL_WATER

# Layout of the `light` array: [ambient, sun, sun_x, sun_y, sun_z] (sun direction of travel, unit).
# Layout of each `lamps` row: [x, y, z, axis_x, axis_y, axis_z, intensity, half_angle_rad].


@numba.njit(cache=True, fastmath=True)
def shade(
    o: np.ndarray,
    d: np.ndarray,
    ray_norm: np.ndarray,
    t: np.ndarray,
    label: np.ndarray,
    normal: np.ndarray,
    lit: np.ndarray,
    albedo_by_label: np.ndarray,
    fp: np.ndarray,
    boards: np.ndarray,
    light: np.ndarray,
    lamps: np.ndarray,
    water: np.ndarray,
    fx: float,
    out: np.ndarray,
    pipes: np.ndarray,
) -> None:
    """Write the RGB radiance reaching the camera along each ray into out (N, 3).

    Args:
        o: (3,) ray origin (camera centre) in `world` [m].
        d: (N, 3) ray directions in `world` (not unit).
        ray_norm: (N,) |d|.
        t: (N,) hit distance in units of |d|; inf for rays that miss.
        label: (N,) LABEL_* of the surface hit.
        normal: (N, 3) unit surface normals in `world`.
        lit: (1 + L, N) 1 where the sun (row 0) or lamp l (row 1 + l) reaches the point.
        albedo_by_label: (256, 3) RGB albedo of untextured labels.
        fp: floor texture parameters (`textures.floor_params`).
        boards: (B, 15) board parameters (`textures.board_params`).
        light: (5,) ambient and sun, see the module layout note.
        lamps: (L, 8) vehicle lamps in `world`, see the module layout note.
        water: (9,) beta_D (3) [1/m], beta_B (3) [1/m], B_inf (3).
        fx: focal length [px], for the pixel footprint of the textures.
        out: (N, 3) float32 output.
        pipes: (P, 16) pipe textures and gloss (`textures.pipe_params`).
    """
    n_lamps = lamps.shape[0]
    same_beta = water[0] == water[3] and water[1] == water[4] and water[2] == water[5]
    for i in range(d.shape[0]):
        lab = label[i]
        if lab == LABEL_WATER:
            for k in range(3):
                out[i, k] = water[6 + k]
            continue
        ti = t[i]
        px = o[0] + ti * d[i, 0]
        py = o[1] + ti * d[i, 1]
        pz = o[2] + ti * d[i, 2]
        r = ti * ray_norm[i]
        w = r / fx
        if lab == LABEL_FLOOR:
            a0, a1, a2 = floor_albedo(px, py, w, fp)
        elif lab >= LABEL_BOARD and lab < LABEL_BOARD + boards.shape[0]:
            b = boards[lab - LABEL_BOARD]
            bx = b[0] * px + b[1] * py + b[2] * pz + b[3]
            by = b[4] * px + b[5] * py + b[6] * pz + b[7]
            a0 = board_albedo(bx, by, w, b[12], b[13], b[14])
            a1 = a0
            a2 = a0
        elif LABEL_PIPE <= lab < LABEL_PIPE + pipes.shape[0] and pipes[lab - LABEL_PIPE, 15] == 0:
            a0, a1, a2 = pipe_albedo(px, py, pz, pipes[lab - LABEL_PIPE], albedo_by_label[lab])
        else:
            a0, a1, a2 = albedo_by_label[lab, 0], albedo_by_label[lab, 1], albedo_by_label[lab, 2]
        nx, ny, nz = normal[i, 0], normal[i, 1], normal[i, 2]
        if lab == LABEL_FLOOR and fp[4] == 2.0:
            nx, ny, nz = ripple_normal(px, py, w, fp)
        e = light[0] * (0.55 - 0.45 * nz)  # NED: up is -z
        cos_sun = -(nx * light[2] + ny * light[3] + nz * light[4])
        if cos_sun > 0.0:
            e += light[1] * cos_sun * lit[0, i]
        e_rgb0, e_rgb1, e_rgb2 = e, e, e
        for m in range(n_lamps):
            s, dist, _, _, _ = _lamp(lamps, m, px, py, pz, nx, ny, nz, lit[1 + m, i])
            if s == 0.0:
                continue
            e_rgb0 += s * math.exp(-water[0] * dist)
            e_rgb1 += s * math.exp(-water[1] * dist)
            e_rgb2 += s * math.exp(-water[2] * dist)
        att0 = math.exp(-water[0] * r)
        att1 = math.exp(-water[1] * r)
        att2 = math.exp(-water[2] * r)
        if same_beta:
            bs0, bs1, bs2 = att0, att1, att2
        else:
            bs0 = math.exp(-water[3] * r)
            bs1 = math.exp(-water[4] * r)
            bs2 = math.exp(-water[5] * r)
        out[i, 0] = a0 * e_rgb0 * att0 + water[6] * (1.0 - bs0)
        out[i, 1] = a1 * e_rgb1 * att1 + water[7] * (1.0 - bs1)
        out[i, 2] = a2 * e_rgb2 * att2 + water[8] * (1.0 - bs2)
        if LABEL_PIPE <= lab < LABEL_PIPE + pipes.shape[0] and pipes[lab - LABEL_PIPE, 12] > 0:
            pp = pipes[lab - LABEL_PIPE]
            s0, s1, s2 = _gloss(px, py, pz, nx, ny, nz, o, light, lamps, lit, i, water, pp)
            kd = 1.0 - pp[12]
            out[i, 0] = (a0 * e_rgb0 * kd + s0) * att0 + water[6] * (1.0 - bs0)
            out[i, 1] = (a1 * e_rgb1 * kd + s1) * att1 + water[7] * (1.0 - bs1)
            out[i, 2] = (a2 * e_rgb2 * kd + s2) * att2 + water[8] * (1.0 - bs2)


@numba.njit(cache=True, fastmath=True, inline="always")
def _lamp(
    lamps: np.ndarray, m: int, px: float, py: float, pz: float, nx: float, ny: float, nz: float,
    lit: float,
) -> tuple[float, float, float, float, float]:  # fmt: skip
    """Lamp m at a point with normal n: irradiance before the water (0: unlit), distance, l.

    Returns the irradiance, the distance to the lamp [m] and the unit direction toward it.
    """
    vx, vy, vz = lamps[m, 0] - px, lamps[m, 1] - py, lamps[m, 2] - pz
    dist = math.sqrt(vx * vx + vy * vy + vz * vz)
    lx, ly, lz = vx / dist, vy / dist, vz / dist
    cos_n = nx * lx + ny * ly + nz * lz
    if cos_n <= 0.0 or lit == 0.0:
        return 0.0, dist, lx, ly, lz
    cos_b = -(lx * lamps[m, 3] + ly * lamps[m, 4] + lz * lamps[m, 5])
    # Beam profile exp(-k (1 - cos theta)), k = 2 ln 2 / theta_half^2: half intensity
    # at theta_half (small-angle exact), smooth and positive all round.
    beam = math.exp(-(1.0 - cos_b) * 1.3862943611198906 / (lamps[m, 7] * lamps[m, 7]))
    return lamps[m, 6] * beam * cos_n / max(dist, 0.05) ** 2, dist, lx, ly, lz


@numba.njit(cache=True, fastmath=True, inline="always")
def _lobe(lx: float, ly: float, lz: float, vx: float, vy: float, vz: float, nx: float,
          ny: float, nz: float, pp: np.ndarray) -> float:  # fmt: skip
    """Fresnel x normalised Blinn-Phong lobe for unit light l, view v and normal n."""
    hx, hy, hz = lx + vx, ly + vy, lz + vz
    hn = math.sqrt(hx * hx + hy * hy + hz * hz)
    if hn < 1e-9:
        return 0.0
    cos_h = (nx * hx + ny * hy + nz * hz) / hn
    if cos_h <= 0.0:
        return 0.0
    f = (
        pp[12]
        + (1.0 - pp[12]) * (1.0 - min(max((lx * hx + ly * hy + lz * hz) / hn, 0.0), 1.0)) ** 5
    )
    return f * (pp[13] + 8.0) / 8.0 * cos_h ** pp[13]


@numba.njit(cache=True, fastmath=True)
def _gloss(
    px: float, py: float, pz: float, nx: float, ny: float, nz: float, o: np.ndarray,
    light: np.ndarray, lamps: np.ndarray, lit: np.ndarray, i: int, water: np.ndarray,
    pp: np.ndarray,
) -> tuple[float, float, float]:  # fmt: skip
    """RGB specular radiance at a glossy pipe point (before the path to the camera)."""
    vx, vy, vz = o[0] - px, o[1] - py, o[2] - pz
    vn = math.sqrt(vx * vx + vy * vy + vz * vz)
    vx, vy, vz = vx / vn, vy / vn, vz / vn
    s0 = s1 = s2 = 0.0
    lx, ly, lz = -light[2], -light[3], -light[4]  # toward the sun
    cos_i = nx * lx + ny * ly + nz * lz
    if light[1] > 0.0 and cos_i > 0.0 and lit[0, i] > 0.0:
        g = light[1] * cos_i * lit[0, i] * _lobe(lx, ly, lz, vx, vy, vz, nx, ny, nz, pp)
        s0, s1, s2 = g, g, g
    for m in range(lamps.shape[0]):
        g, dist, lx, ly, lz = _lamp(lamps, m, px, py, pz, nx, ny, nz, lit[1 + m, i])
        if g == 0.0:
            continue
        g *= _lobe(lx, ly, lz, vx, vy, vz, nx, ny, nz, pp)
        s0 += g * math.exp(-water[0] * dist)
        s1 += g * math.exp(-water[1] * dist)
        s2 += g * math.exp(-water[2] * dist)
    return s0, s1, s2


@numba.njit(cache=True)
def floor_points_in_rects(
    o: np.ndarray,
    d: np.ndarray,
    t: np.ndarray,
    label: np.ndarray,
    rects: np.ndarray,
    idx: np.ndarray,
) -> np.ndarray:
    """(N,) bool: the rays idx whose floor hit (x, y) lies in a rect (R, 4) [x0, x1, y0, y1]."""
    sel = np.zeros(d.shape[0], dtype=np.bool_)
    if rects.shape[0] == 0:
        return sel
    x0, x1 = rects[:, 0].min(), rects[:, 1].max()
    y0, y1 = rects[:, 2].min(), rects[:, 3].max()
    for i in idx:
        if label[i] != LABEL_FLOOR:
            continue
        x = o[0] + t[i] * d[i, 0]
        y = o[1] + t[i] * d[i, 1]
        if x < x0 or x > x1 or y < y0 or y > y1:
            continue  # outside the union's bounding box: most of the floor
        for j in range(rects.shape[0]):
            if rects[j, 0] <= x <= rects[j, 1] and rects[j, 2] <= y <= rects[j, 3]:
                sel[i] = True
                break
    return sel


@numba.njit(cache=True)
def floor_hits(
    o: np.ndarray, R: np.ndarray, rays_cam: np.ndarray, z_floor: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Rays (N, 3) of a camera at o with rotation R (T_world_cam), hitting the floor z = z_floor.

    Returns the world directions d = R rays (N, 3) and the floor hits: t (in units of |d|),
    label (LABEL_FLOOR or LABEL_WATER) and normal (up, -z).
    """
    n = rays_cam.shape[0]
    d = np.empty((n, 3), np.float32)
    t = np.empty(n, np.float32)
    label = np.empty(n, np.int16)
    normal = np.zeros((n, 3), np.float32)
    h = z_floor - o[2]
    for i in range(n):
        x, y, z = rays_cam[i, 0], rays_cam[i, 1], rays_cam[i, 2]
        for k in range(3):
            d[i, k] = R[k, 0] * x + R[k, 1] * y + R[k, 2] * z
        normal[i, 2] = -1.0
        if d[i, 2] > 1e-6 and h > 0.0:
            t[i] = h / d[i, 2]
            label[i] = LABEL_FLOOR
        else:
            t[i] = np.inf
            label[i] = LABEL_WATER
    return d, t, label, normal


def smooth_pipe_normals(
    o: np.ndarray, d: np.ndarray, t: np.ndarray, label: np.ndarray, n: np.ndarray, scene: Scene
) -> None:
    """Replace the facet normals of pipe sides by the exact cylinder normals (o: (3,) or (N, 3))."""
    for i, pipe in enumerate(scene.pipes):
        sel = np.flatnonzero(label == LABEL_PIPE + i)
        if not len(sel):
            continue
        r = (o if o.ndim == 1 else o[sel]) + t[sel, None] * d[sel] - pipe.center_world
        a = pipe.direction_world
        along = r @ a
        radial = r - along[:, None] * a
        rn = np.linalg.norm(radial, axis=1)
        ok = (np.abs(along) < pipe.length_m / 2 - 1e-4) & (rn > 1e-9)
        n[sel[ok]] = radial[ok] / rn[ok, None]
