"""The dark rim of a shaded cylinder: a limb's edge moved to where the pipe begins (compiled).

A matte pipe lit from near the camera darkens towards its limbs (the surface turns away from
the light; darkest at the silhouette), then brightens over a few pixels towards its middle.
Against a floor of about the rim's brightness (the pipe's own shadow, a pale floor beside a
white pipe) the limb itself is a weak darkening, and the strongest gradient of the profile is
the shading ramp 1.5-7 px inside it. Where chromaticity tells the pipe from its floor, the
material test (`kernels.material_mask`) refuses that ramp (the pipe's colour on both sides of
it); an achromatic pipe's edge test has only the brightness, so there a brightening into the
pipe that has a darkening just outside it (the rim's valley between them) is taken to be the
ramp, and the edge is moved to the valley's darkest point, the silhouette
(`EdgeConfig.rim_onset`, `rim_reach_px`; 0, off, on the colour path).
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True, nogil=True)
def _brightness(vals: np.ndarray, i: int, m: int) -> float:
    """The channel sum of profile i at sample m, smoothed [1, 2, 1] / 4 along the profile."""
    d = 0.0
    for c in range(3):
        d += 0.25 * vals[i, m - 1, c] + 0.5 * vals[i, m, c] + 0.25 * vals[i, m + 1, c]
    return d


@numba.njit(cache=True, nogil=True)
def _brightening(vals: np.ndarray, i: int, j: int) -> float:
    """The brightness change into the pipe at gradient sample j of profile i (smoothed)."""
    return _brightness(vals, i, j + 3) - _brightness(vals, i, j + 1)


@numba.njit(cache=True, nogil=True)
def rim_onset(
    k: np.ndarray, g: np.ndarray, vals: np.ndarray, pos: np.ndarray, ok: np.ndarray,
    fraction: float, reach_px: float,
) -> None:  # fmt: skip
    """Move each edge on a shading ramp to the darkest point of the rim outside it, in place.

    An edge that brightens into the pipe moves to the darkest sample within `reach_px`
    outside it (sub-pixel: the parabola's vertex) when that is a valley: the brightness falls
    into it from outside, by at least `fraction` of the edge's brightening per sample, within
    `reach_px` further out. Its strength stays the edge's (the pipe's contrast). Signed
    brightness changes, not the gradient magnitude: at the valley the colour may still turn.

    Args:
        k: (G,) offsets of the gradient samples along the profiles [px], increasing into the
            pipe (gradient sample j is profile sample j + 2).
        g: (N, G) the gradients the edges were picked on.
        vals: (N, G + 4, 3) the profiles' colours.
        pos: (N,) the picked edges' offsets [px] (`kernels.pick_peaks`), changed in place.
        ok: (N,) their validity.
        fraction: the darkening's least slope, of the edge's brightening (0: off).
        reach_px: how far outside the edge the rim and the darkening are looked for [px].
    """
    n, G = g.shape
    if fraction <= 0.0 or G < 3:
        return
    dk = k[1] - k[0]
    reach = max(int(round(reach_px / dk)), 2)
    for i in range(n):
        if not ok[i]:
            continue
        j0 = min(max(int(round((pos[i] - k[0]) / dk)), 1), G - 2)
        if _brightening(vals, i, j0) <= 0.0:
            continue  # the pipe is darker than its outside here: no rim ahead of this edge
        m_lo, m_hi = max(j0 + 2 - reach, 3), j0 + 2  # profile samples outside the edge
        mb, y_min = -1, 1e30
        for m in range(m_lo, m_hi):
            y = _brightness(vals, i, m)
            if y < y_min:
                mb, y_min = m, y
        if mb <= m_lo:
            continue  # still darkening at the reach: no valley here
        # the darkening into the valley: the brightness falls by fraction x the edge's rise
        thr = fraction * _brightening(vals, i, j0)
        dark = False
        for j in range(mb - 3, max(mb - 2 - reach, 0) - 1, -1):
            if -_brightening(vals, i, j) >= thr:
                dark = True
                break
        if not dark:
            continue
        y0, ym, yp = y_min, _brightness(vals, i, mb - 1), _brightness(vals, i, mb + 1)
        den = ym - 2.0 * y0 + yp
        frac = 0.5 * (ym - yp) / den if den > 0 else 0.0
        pos[i] = k[mb - 2] + min(max(frac, -0.5), 0.5) * dk
