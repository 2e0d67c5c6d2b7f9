"""Pipe colours and finishes, rippled sand, and pipe-free clutter, each against first principles.

The renderer's light is checked in a noise-free, lossless condition (no attenuation, no
backscatter, no blur, no vignetting, no sensor noise): a pixel's linear value is then the
radiance leaving the surface, which the tests compute themselves from the truth's geometry
(the point from the depth, the normal from the cylinder, the half-vector from the sun and the
camera), not from the renderer's code.
"""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np
import pytest
from conftest import make_scene, ray_cylinder_mask

from pipevision.errors import ConfigError
from pipevision.sim.render.materials import (
    F0_PLASTIC_IN_WATER,
    PIPE_COLOURS,
    PIPE_MATERIALS,
    PipeMaterial,
    pipe_colour,
)
from pipevision.sim.render.renderer import Renderer
from pipevision.sim.render.scene import Cable, Floor, Pipe
from pipevision.sim.render.truth import LABEL_CLUTTER, LABEL_FLOOR, LABEL_PIPE
from pipevision.sim.render.water import WaterCondition

AMBIENT, SUN = 0.4, 0.6
SUN_DIR = np.array([0.25, -0.15, 1.0])  # direction the light travels (NED), the default's


def lossless(
    ambient: float = AMBIENT, sun: float = SUN, sun_dir: np.ndarray = SUN_DIR
) -> WaterCondition:
    """Clear water without loss: the image is the surface radiance, through the gamma only."""
    zero = (0.0, 0.0, 0.0)
    return WaterCondition(
        name="lossless", beta_D=zero, beta_B=zero, B_inf=zero, ambient=ambient, sun=sun,
        sun_dir_world=tuple(sun_dir), psf_sigma_px=0.0, full_well_e=1e12, read_noise=0.0,
        vignetting=0.0,
    )  # fmt: skip


def linear(bgr: np.ndarray) -> np.ndarray:
    """(H, W, 3) RGB linear radiance from a rendered BGR uint8 image (display gamma 1/2.2)."""
    return (bgr[..., ::-1].astype(float) / 255.0) ** 2.2


@pytest.fixture(scope="module")
def half_rig(sim_rig):
    """calib/sim at 646x482: pipes wide enough for interior pixels, renders cheap."""
    return sim_rig.scaled(0.5)


def surface_geometry(pair, pipe: Pipe):
    """Per pixel of the left image: world point (H, W, 3), the cylinder's normal, the view."""
    rays = pair.rig.left.pixel_rays().astype(float)  # (H, W, 3), z = 1
    P_cam = rays * np.where(np.isfinite(pair.truth.left.depth), pair.truth.left.depth, 0)[..., None]
    T = pair.truth.T_world_cam
    P = P_cam @ T[:3, :3].T + T[:3, 3]
    r = P - pipe.center_world
    a = pipe.direction_world
    radial = r - (r @ a)[..., None] * a
    n = radial / np.maximum(np.linalg.norm(radial, axis=-1, keepdims=True), 1e-12)
    v = T[:3, 3] - P
    v /= np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)
    return P, n, v


def interior(mask: np.ndarray, px: int = 2) -> np.ndarray:
    """The mask eroded by px pixels (away from the anti-aliased silhouette)."""
    k = np.ones((2 * px + 1, 2 * px + 1), np.uint8)
    return cv2.erode(mask.astype(np.uint8), k) > 0


def test_named_colours_are_albedo_times_irradiance(half_rig, robot):
    r = Renderer(half_rig, lossless(sun=0.0), robot=robot)  # ambient only: no shadows
    scene = make_scene(robot, 0, arm=None)
    for name, rgb in PIPE_COLOURS.items():
        pipe = dataclasses.replace(scene.pipes[0], rgb=rgb)
        pair = r.render(dataclasses.replace(scene, pipes=(pipe,)), 0)
        mask = interior(pair.truth.left.pipe_mask(0))
        assert mask.sum() > 500
        _, n, _ = surface_geometry(pair, pipe)
        E = AMBIENT * (0.55 - 0.45 * n[..., 2])  # downwelling sky: up (-z) brighter
        expected = np.asarray(rgb) * E[..., None]
        got = linear(pair.left)
        ratio = got[mask].mean(axis=0) / expected[mask].mean(axis=0)
        np.testing.assert_allclose(ratio, 1.0, atol=0.04, err_msg=name)


def test_gloss_highlight_sits_where_the_half_vector_meets_the_normal(half_rig, robot):
    r = Renderer(half_rig, lossless(), robot=robot)
    scene = make_scene(robot, 5, arm=None)  # seed 5: the highlight's pixel is in view
    black = dataclasses.replace(scene.pipes[0], rgb=PIPE_COLOURS["black"])
    gloss = dataclasses.replace(black, material=PIPE_MATERIALS["gloss"])
    matte_pair = r.render(dataclasses.replace(scene, pipes=(black,)), 0)
    gloss_pair = r.render(dataclasses.replace(scene, pipes=(gloss,)), 0)
    mask = interior(gloss_pair.truth.left.pipe_mask(0))
    _, n, v = surface_geometry(gloss_pair, gloss)
    to_sun = -SUN_DIR / np.linalg.norm(SUN_DIR)
    h = to_sun + v
    h /= np.linalg.norm(h, axis=-1, keepdims=True)
    cos_h = np.clip(np.einsum("...k,...k", n, h), 0, 1)
    cos_i = np.clip(n @ to_sun, 0, 1)
    ks, s = gloss.material.specular, gloss.material.shininess
    fresnel = ks + (1 - ks) * (1 - np.clip(np.einsum("...k,...k", to_sun, h), 0, 1)) ** 5
    spec = SUN * cos_i * fresnel * (s + 8) / 8 * cos_h**s  # normalised Blinn-Phong
    measured = (linear(gloss_pair.left) - (1 - ks) * linear(matte_pair.left)).mean(axis=-1)
    assert cos_h[mask].max() > 0.995, "the scene should hold a highlight in view"
    peak = np.unravel_index(np.argmax(np.where(mask, measured, -1)), mask.shape)
    assert cos_h[peak] > cos_h[mask].max() - 0.003  # at the half-vector's pixel
    assert measured[peak] == pytest.approx(spec[mask].max(), rel=0.12)
    far = mask & (cos_h < 0.97)  # off the lobe: the surface is the matte one, times (1 - F0)
    assert np.abs(measured[far]).mean() < 0.003
    assert ks == pytest.approx(F0_PLASTIC_IN_WATER) and 0.003 < ks < 0.004


def test_faded_and_fouled_paint_change_the_pipe_in_patches(half_rig, robot):
    r = Renderer(half_rig, "clear", robot=robot)
    scene = make_scene(robot, 1, arm=None)
    red = dataclasses.replace(scene.pipes[0], rgb=pipe_colour("red"))

    def pipe_pixels(material: PipeMaterial) -> np.ndarray:
        pair = r.render(
            dataclasses.replace(scene, pipes=(dataclasses.replace(red, material=material),)), 3
        )
        return pair.left[interior(pair.truth.left.pipe_mask(0))].astype(float)

    matte = pipe_pixels(PipeMaterial())
    faded = pipe_pixels(PIPE_MATERIALS["faded"])
    fouled = pipe_pixels(PIPE_MATERIALS["fouled"])

    def red_share(px: np.ndarray) -> np.ndarray:  # R / (R + G + B): blind to the shading
        return px[:, 2] / np.maximum(px.sum(axis=1), 1.0)

    loss = red_share(matte) - red_share(faded)  # per pixel: same geometry, light and noise
    assert loss.mean() > 0.05  # paler, less red
    assert np.percentile(loss, 90) - np.percentile(loss, 10) > 0.05  # in patches
    grown = fouled[:, 1] > fouled[:, 2]  # green above red: the growth, not the red paint
    assert 0.2 < grown.mean() < 0.7
    assert not np.any(matte[:, 1] > matte[:, 2] + 10)
    other = pipe_pixels(dataclasses.replace(PIPE_MATERIALS["fouled"], pattern_seed=5))
    assert not np.array_equal(other, fouled)
    with pytest.raises(ConfigError, match="fade must be in"):
        PipeMaterial(fade=1.5)


def test_sand_ripples_shade_the_floor_like_their_slopes(half_rig, robot):
    low_sun = np.array([0.8, 0.3, 0.6])  # a low sun: the slopes' shading is strong
    r = Renderer(half_rig, lossless(sun_dir=low_sun), robot=robot)
    base = make_scene(robot, 0, arm=None)
    floors = {}
    for kind in ("sand", "ripples"):
        floor = Floor(depth_m=base.floor.depth_m, kind=kind, tile_yaw_rad=0.4)
        floors[kind] = r.render(dataclasses.replace(base, floor=floor, pipes=()), 0)
    sand, rip = floors["sand"], floors["ripples"]
    np.testing.assert_array_equal(sand.truth.left.depth, rip.truth.left.depth)  # no geometry
    seen = rip.truth.left.labels == LABEL_FLOOR
    lum_sand, lum_rip = linear(sand.left).mean(-1)[seen], linear(rip.left).mean(-1)[seen]
    # Expected Lambert factor of h = A sin(k (x' + warp(y'))) by finite differences of h.
    fl = Floor(kind="ripples", tile_yaw_rad=0.4)
    P, _, _ = surface_geometry(rip, Pipe((0, 0, 0), (1, 0, 0)))
    c, s = np.cos(fl.tile_yaw_rad), np.sin(fl.tile_yaw_rad)

    def height(x, y):
        xr, yr = c * x + s * y, -s * x + c * y
        warp = 0.04 * np.sin(2 * np.pi * yr / 0.8) + 0.015 * np.sin(2 * np.pi * yr / 0.31 + 1.3)
        return fl.ripple_height_m * np.sin(2 * np.pi / fl.ripple_m * (xr + warp))

    x, y, e = P[..., 0][seen], P[..., 1][seen], 1e-5
    hx = (height(x + e, y) - height(x - e, y)) / (2 * e)
    hy = (height(x, y + e) - height(x, y - e)) / (2 * e)
    n = np.column_stack([-hx, -hy, -np.ones_like(hx)])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    to_sun = -low_sun / np.linalg.norm(low_sun)
    lambert = AMBIENT * (0.55 - 0.45 * n[:, 2]) + SUN * np.clip(n @ to_sun, 0, None)
    assert lum_rip.std() > 2 * lum_sand.std()  # the relief, not the albedo, makes the contrast
    assert np.corrcoef(lambert, lum_rip)[0, 1] > 0.9


def test_a_rope_is_as_wide_as_its_radius_says(sim_rig, robot):
    r = Renderer(sim_rig, "clear", robot=robot)
    base = make_scene(robot, 0, arm=None)
    pipe = base.pipes[0]
    z = base.floor.depth_m - 0.008
    c, d = pipe.center_world, pipe.direction_world
    ends = [tuple(float(q) for q in (c[0] + k * d[0], c[1] + k * d[1], z)) for k in (-0.4, 0.4)]
    rope = Cable(tuple(ends), radius_m=0.008)
    pair = r.render(dataclasses.replace(base, pipes=(), clutter=(rope,)), 0)
    got = pair.truth.left.labels == LABEL_CLUTTER
    T = pair.truth.T_world_cam
    rays = sim_rig.left.pixel_rays().reshape(-1, 3).astype(float) @ T[:3, :3].T
    o = np.broadcast_to(T[:3, 3], rays.shape)
    as_cylinder = Pipe(ends[0], ends[1], radius_m=rope.radius_m)  # the open tube, capless
    expected = ray_cylinder_mask(o, rays, as_cylinder, got.shape)
    assert expected.sum() > 1000
    assert got.sum() / expected.sum() == pytest.approx(np.sinc(1 / 12), abs=0.04)  # 12-gon
    assert (got & expected).sum() / (got | expected).sum() > 0.85
    # Thinner than the pipe by its radii's ratio at the same place.
    with_pipe = r.render(dataclasses.replace(base, clutter=()), 0)
    ratio = got.sum() / with_pipe.truth.left.pipe_mask(0).sum()
    assert ratio < 0.25


def test_pipe_free_clutter_scenes(small_rig, robot):
    r = Renderer(small_rig, "clear", robot=robot)
    scene = make_scene(robot, 4, arm=None, with_pipe=False, rocks=3, cables=2, parts=1)
    assert not scene.pipes and len(scene.clutter) == 6
    again = make_scene(robot, 4, arm=None, with_pipe=False, rocks=3, cables=2, parts=1)
    assert again.clutter[0] == scene.clutter[0]
    pair = r.render(scene, 0)
    labels = pair.truth.left.labels
    assert not np.any((labels >= LABEL_PIPE) & (labels < LABEL_PIPE + 10))
    assert np.any(labels >= LABEL_CLUTTER)
    plain = make_scene(robot, 4, arm=None)
    assert plain.pipes[0].rgb == PIPE_COLOURS["yellow"] and plain.pipes[0].material.plain
    assert make_scene(robot, 4, arm=None, rocks=2).pipes == plain.pipes  # drawn after the pipe
    with pytest.raises(ConfigError, match="unknown pipe colour"):
        make_scene(robot, 4, pipe_colour="mauve")
