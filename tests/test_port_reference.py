"""The flat-port ray model against an independent tracer written here from first principles.

The reference shares no code with `pipevision.housing`: the lens is OpenCV's (cv2.projectPoints
for the distortion), Snell's law is applied in its tangential form (the tangential component of
the unit direction scales by n1 / n2, the normal one fills the unit length) and the ray is
marched plane by plane. Conventions checked on the way: d0 is the distance from the projection
centre to the INNER (air-glass) face along the normal, the water ray starts on the OUTER face
(d0 + thickness), the normal points out into the water, and the right camera's rays reach `cam`
through T_left_right = inv(T_right_left).
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from pipevision.camera import CameraModel
from pipevision.housing import FlatPort, RefractiveCamera, RefractiveRig
from pipevision.sim.render.port_rays import floor_hits_from, from_centre
from pipevision.sim.render.scene import Floor, Scene

N_AIR = 1.0


def snell(d: np.ndarray, n: np.ndarray, n1: float, n2: float) -> np.ndarray:
    """Unit directions (N, 3) after a surface of unit normal n (along the travel), n1 -> n2."""
    cos_i = d @ n
    tang = d - cos_i[:, None] * n  # the tangential part, scaled by n1 / n2 (Snell)
    tang = tang * (n1 / n2)
    cos_t = np.sqrt(1.0 - np.sum(tang * tang, axis=1))
    return tang + cos_t[:, None] * n


def trace(a: np.ndarray, d0: float, n: np.ndarray, t: float, n_g: float, n_w: float):
    """The water ray (origin on the outer face, unit direction) of unit air directions a."""
    x1 = a * (d0 / (a @ n))[:, None]  # the inner face: n . X = d0
    g = snell(a, n, N_AIR, n_g)
    x2 = x1 + g * ((d0 + t - x1 @ n) / (g @ n))[:, None]  # the outer face: n . X = d0 + t
    w = snell(g, n, n_g, n_w)
    return x2, w


def tilted(rng: np.random.Generator, max_deg: float) -> np.ndarray:
    """A unit normal tilted up to max_deg from the optical axis, in a random azimuth."""
    tilt, az = np.radians(rng.uniform(0.0, max_deg)), rng.uniform(0.0, 2 * np.pi)
    return np.array([np.sin(tilt) * np.cos(az), np.sin(tilt) * np.sin(az), np.cos(tilt)])


def random_port(rng: np.random.Generator) -> FlatPort:
    return FlatPort(
        d0_m=rng.uniform(0.010, 0.040), normal=tilted(rng, 5.0),
        thickness_m=rng.uniform(0.005, 0.020), n_glass=rng.uniform(1.47, 1.52),
        n_water=rng.uniform(1.33, 1.345),
    )  # fmt: skip


def random_lens(rng: np.random.Generator) -> CameraModel:
    K = np.array([[rng.uniform(500, 900), 0, rng.uniform(300, 340)],
                  [0, rng.uniform(500, 900), rng.uniform(220, 260)], [0, 0, 1.0]])  # fmt: skip
    D = np.array([rng.uniform(-0.1, 0.0), rng.uniform(0.0, 0.05), *rng.uniform(-5e-4, 5e-4, 2), 0])
    return CameraModel(640, 480, K, D, "plumb_bob", "lens")


def cv_pixels(lens: CameraModel, a: np.ndarray) -> np.ndarray:
    """OpenCV's distorted pixels of camera-frame directions a (N, 3)."""
    uv, _ = cv2.projectPoints(a.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), lens.K, lens.D)
    return uv.reshape(-1, 2)


def cv_normalize(lens: CameraModel, uv: np.ndarray) -> np.ndarray:
    """Undistorted normalised coordinates of pixels: OpenCV's estimate, then Newton on its
    forward distortion (numerical 2x2 Jacobians) to |pixel error| < 1e-10 px."""
    xy = cv2.undistortPoints(uv.reshape(-1, 1, 2), lens.K, lens.D).reshape(-1, 2)
    h = 1e-7
    for _ in range(20):
        f = cv_pixels(lens, np.column_stack([xy, np.ones(len(xy))])) - uv
        if np.max(np.abs(f)) < 1e-10:
            break
        J = np.empty((len(xy), 2, 2))
        for j in range(2):
            e = xy.copy()
            e[:, j] += h
            J[:, :, j] = (cv_pixels(lens, np.column_stack([e, np.ones(len(e))])) - uv - f) / h
        xy = xy - np.linalg.solve(J, f[:, :, None])[:, :, 0]
    return xy


def air_rays(lens: CameraModel, rng: np.random.Generator, k: int = 400) -> np.ndarray:
    """k unit air directions inside the image (drawn in normalised coordinates)."""
    x = rng.uniform(-0.5, 0.5, k) * lens.width / lens.fx
    y = rng.uniform(-0.5, 0.5, k) * lens.height / lens.fy
    a = np.column_stack([x, y, np.ones(k)])
    return a / np.linalg.norm(a, axis=1, keepdims=True)


def point_ray_distance(P: np.ndarray, o: np.ndarray, d: np.ndarray) -> np.ndarray:
    w = P - o
    return np.linalg.norm(w - np.sum(w * d, axis=1)[:, None] * d, axis=1)


CASES = range(12)


@pytest.mark.parametrize("seed", CASES)
def test_back_projection_matches_the_reference(seed):
    rng = np.random.default_rng(seed)
    port, lens = random_port(rng), random_lens(rng)
    cam = RefractiveCamera(lens, port)
    a = air_rays(lens, rng)
    o_ref, w_ref = trace(a, port.d0_m, port.normal, port.thickness_m, port.n_glass, port.n_water)
    o, w = cam.water_rays(cv_pixels(lens, a))
    np.testing.assert_allclose(o @ port.normal, port.d0_m + port.thickness_m, atol=1e-15)
    np.testing.assert_allclose(o, o_ref, atol=1e-12)
    np.testing.assert_allclose(w, w_ref, atol=1e-11)
    # where the rays are at 0.3-5 m: the same points to 1e-9 m
    s = rng.uniform(0.3, 5.0, len(a))[:, None]
    assert np.max(np.linalg.norm((o + s * w) - (o_ref + s * w_ref), axis=1)) < 1e-9


@pytest.mark.parametrize("seed", CASES)
def test_forward_projection_matches_the_reference(seed):
    rng = np.random.default_rng(100 + seed)
    port, lens = random_port(rng), random_lens(rng)
    cam = RefractiveCamera(lens, port)
    a0 = air_rays(lens, rng)
    o0, w0 = trace(a0, port.d0_m, port.normal, port.thickness_m, port.n_glass, port.n_water)
    P = o0 + rng.uniform(0.2, 6.0, len(a0))[:, None] * w0  # water points in view
    a = cam.air_directions(P)
    o, w = trace(a, port.d0_m, port.normal, port.thickness_m, port.n_glass, port.n_water)
    assert np.max(point_ray_distance(P, o, w)) < 1e-9
    np.testing.assert_allclose(cam.project(P), cv_pixels(lens, a0), atol=1e-6)


def test_renderer_rays_match_the_reference():
    """The renderer's per-pixel water rays and floor hits (`sim.render.port_rays`): exact ones."""
    rng = np.random.default_rng(7)
    port, lens = random_port(rng), random_lens(rng).scaled(0.25)
    cam = RefractiveCamera(lens, port)
    o, w = cam.pixel_rays()  # what `Renderer._cast` traces
    u, v = np.meshgrid(np.arange(lens.width, dtype=float), np.arange(lens.height, dtype=float))
    xy = cv_normalize(lens, np.column_stack([u.ravel(), v.ravel()]))
    a = np.column_stack([xy, np.ones(len(xy))])
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    o_ref, w_ref = trace(a, port.d0_m, port.normal, port.thickness_m, port.n_glass, port.n_water)
    np.testing.assert_allclose(o, o_ref, atol=1e-9)
    np.testing.assert_allclose(w, w_ref, atol=1e-8)
    # the floor 2 m below a camera looking down: hit points as seen from the centre
    T = np.eye(4)  # camera z along world z (NED: down), 2 m above the floor
    T[:3, 3] = [0.3, -0.2, 1.0]
    scene = Scene(floor=Floor(depth_m=3.0), pipes=(), T_world_vehicle=np.eye(4))
    ow, dw, t, label, normal = floor_hits_from(T, o, w, scene)
    d_c, hits, path = from_centre(T[:3, 3], ow, dw, (t, label, normal))
    s_ref = (3.0 - (o_ref[:, 2] + 1.0)) / w_ref[:, 2]  # camera z is world z (down) here
    hit_ref = o_ref + s_ref[:, None] * w_ref
    np.testing.assert_allclose(d_c, hit_ref, atol=1e-5)  # float32 in the renderer
    np.testing.assert_allclose(path, s_ref, rtol=1e-5)


def test_right_camera_rays_reach_cam_through_T_left_right():
    from pipevision.stereo import StereoRig
    from pipevision.vision.pose.refractive import PortGeometry

    rng = np.random.default_rng(3)
    lens = random_lens(rng)
    cams = [RefractiveCamera(lens, random_port(rng)) for _ in range(2)]
    R = cv2.Rodrigues(np.array([0.01, -0.02, 0.005]))[0]
    T_rl = np.eye(4)
    T_rl[:3, :3], T_rl[:3, 3] = R, [-0.28, 0.003, 0.001]
    rig = RefractiveRig(cams[0], cams[1], T_rl)
    geo = PortGeometry(StereoRig(lens, lens, T_rl), rig)
    a = air_rays(lens, rng, 50)
    p = cams[1].port
    o_r, w_r = trace(a, p.d0_m, p.normal, p.thickness_m, p.n_glass, p.n_water)
    T_lr = np.linalg.inv(T_rl)  # right-camera points into `cam`
    uv_undist = cv_pixels(CameraModel(640, 480, lens.K, np.zeros(5), "plumb_bob", "k"), a)
    o, w = geo.rays(uv_undist, right=True)
    np.testing.assert_allclose(o, o_r @ T_lr[:3, :3].T + T_lr[:3, 3], atol=1e-9)
    np.testing.assert_allclose(w, w_r @ T_lr[:3, :3].T, atol=1e-9)
