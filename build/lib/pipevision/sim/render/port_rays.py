"""Water rays behind flat ports for the renderer: floor hits, hits seen from the centre, regions.

The renderer's shading and shadow kernels take one ray origin (the camera centre); rays behind a
port start on its outer surface. `from_centre` hands them the exact hit points as seen from the
centre instead, with the water path as the range.
"""

from __future__ import annotations

import numpy as np

from pipevision.housing import RefractiveCamera, RefractiveRig
from pipevision.projection import clip_near
from pipevision.sim.render.scene import Scene
from pipevision.sim.render.truth import LABEL_FLOOR, LABEL_WATER
from pipevision.stereo import StereoRig

_F32 = np.float32


def check_lenses(rig: StereoRig, housing: RefractiveRig | None) -> None:
    """Raise ValueError unless the renderer's rig is the housing's lenses (or no housing)."""
    if housing is not None and not (
        housing.left.lens == rig.left
        and housing.right.lens == rig.right
        and np.allclose(housing.T_right_left, rig.T_right_left, atol=1e-12)
    ):
        raise ValueError("Renderer: rig is not the housing's lenses; pass rig=housing.lens_rig()")


def floor_hits_from(
    T_world_cam: np.ndarray, origins_cam: np.ndarray, rays_cam: np.ndarray, scene: Scene
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """`shading.floor_hits` for rays with their own origins (N, 3) [m] and directions (N, 3).

    Returns the world origins o (N, 3) and directions d (N, 3), and the floor hits: t (in units
    of |d|), label (LABEL_FLOOR or LABEL_WATER) and normal (up, -z).
    """
    R = T_world_cam[:3, :3]
    o = origins_cam @ R.T + T_world_cam[:3, 3]
    d = np.ascontiguousarray(rays_cam @ R.T, _F32)
    h = scene.floor.depth_m - o[:, 2]
    down = (d[:, 2] > 1e-6) & (h > 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(down, h / d[:, 2], np.inf).astype(_F32)
    label = np.where(down, LABEL_FLOOR, LABEL_WATER).astype(np.int16)
    normal = np.zeros((len(d), 3), _F32)
    normal[:, 2] = -1.0
    return o, d, t, label, normal


def from_centre(
    c: np.ndarray, o: np.ndarray, d: np.ndarray, hits: tuple[np.ndarray, np.ndarray, np.ndarray]
) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray, np.ndarray], np.ndarray]:
    """Hits of rays o + t d (unit d) as seen from the centre c: directions hit - c and t = 1.

    Shading and shadows use only the hit point c + t d and the range; the range is the water
    path, returned as the third value (N,) [m] for `shade`'s ray_norm (t = 1). Rays that miss
    keep their direction and t = inf.
    """
    t, label, normal = hits
    hit = np.isfinite(t)
    d_c = d.astype(float)
    d_c[hit] = o[hit] + t[hit, None] * d_c[hit] - c
    path = np.where(hit, t, 1.0).astype(_F32)  # the water path [m] (d is unit)
    return d_c.astype(_F32), (np.where(hit, 1.0, np.inf).astype(_F32), label, normal), path


def air_points(V_cam: np.ndarray, housing: RefractiveCamera) -> np.ndarray:
    """(K, 3) unit air directions of the vertices in the water beyond the port (for regions).

    The image of a vertex through the port is the lens' image of its air direction, so the
    convex outline of these directions stands for the mesh's image (nearly convex: the margin
    of the renderer's regions covers the difference).
    """
    port = housing.port
    P = clip_near(V_cam, port.d0_m + port.thickness_m + 0.01)
    if not len(P):
        return P
    a = housing.air_directions(P)
    return a[np.isfinite(a).all(axis=1)]
