"""Per-ray shading kernel: albedo, Lambertian light, water attenuation and veiling light.

One fused numba loop over the rays, because numpy spends its time in temporaries here: the
renderer shades 2.5 million rays per full-resolution pair.

For each ray with hit distance t (in units of its direction d, so the range is t |d|):
    J = albedo * E,    E = ambient (0.55 + 0.45 up.n) + sun max(0, -n.L) lit_0
                         + sum_l I_l beam_l(theta) max(0, n.l_l) lit_l exp(-beta_D d_l) / d_l^2
    I = J exp(-beta_D r) + B_inf (1 - exp(-beta_B r))      (B_inf alone for rays that miss)
"""

from __future__ import annotations

import math

import numba
import numpy as np

from pipevision.sim.render.scene import Scene
from pipevision.sim.render.textures import board_albedo, floor_albedo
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
        else:
            a0, a1, a2 = albedo_by_label[lab, 0], albedo_by_label[lab, 1], albedo_by_label[lab, 2]
        nx, ny, nz = normal[i, 0], normal[i, 1], normal[i, 2]
        e = light[0] * (0.55 - 0.45 * nz)  # NED: up is -z
        cos_sun = -(nx * light[2] + ny * light[3] + nz * light[4])
        if cos_sun > 0.0:
            e += light[1] * cos_sun * lit[0, i]
        e_rgb0, e_rgb1, e_rgb2 = e, e, e
        for m in range(n_lamps):
            vx, vy, vz = lamps[m, 0] - px, lamps[m, 1] - py, lamps[m, 2] - pz
            dist = math.sqrt(vx * vx + vy * vy + vz * vz)
            lx, ly, lz = vx / dist, vy / dist, vz / dist
            cos_n = nx * lx + ny * ly + nz * lz
            if cos_n <= 0.0 or lit[1 + m, i] == 0.0:
                continue
            cos_b = -(lx * lamps[m, 3] + ly * lamps[m, 4] + lz * lamps[m, 5])
            # Beam profile exp(-k (1 - cos theta)), k = 2 ln 2 / theta_half^2: half intensity
            # at theta_half (small-angle exact), smooth and positive all round.
            beam = math.exp(-(1.0 - cos_b) * 1.3862943611198906 / (lamps[m, 7] * lamps[m, 7]))
            s = lamps[m, 6] * beam * cos_n / max(dist, 0.05) ** 2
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
