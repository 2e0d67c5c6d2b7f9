"""Is the published covariance the truth? NEES and the Cramér-Rao ratio per block and condition.

    .venv/bin/python tools/bench_consistency.py [--scenes 40] [--draws 5] [--quick]
        [--conditions clear,slightly_turbid,night,flat_ports] [--binning 2] [--workers 1]

Each condition: seeded random scenes (pipe 1-2.5 m, ends in view, gravity given with the IMU's
0.5 deg tilt error drawn per pair), each rendered with several sensor-noise draws by
pipevision's renderer (`sim.render`), every pair detected on its own (no tracking). For every
detection, in the basis B of the plane normal to the TRUE axis (DESIGN.md section 8):

- across-axis position: e = B^T (axis_point - true axis), C = B^T C_pp B (2 DOF);
- direction: e = B^T (axis_dir - true dir), C = B^T C_dd B (2 DOF);
- along-axis end: e = d . (end_point - true end cap centre), its variance (1 DOF);
- 6-DOF pose: [position; rotation vector] of T_cam_pipe against the truth, `covariance`.

C comes from the JSON's `cov_axis` (the observable covariance: no gravity used) and
`covariance` (the pose). NEES = e^T C^-1 e: mean k (DOF) when C is right; "> 99.9%": the
fraction above the chi-square 99.9% point (0.1% when right). CRB ratio: the block's RMS error
over the root of its mean Cramér-Rao bound (`vision.pose.cramer_rao`, the renderer's noise
model and the true image geometry; 1 is the best any estimator can do). flat_ports: the
`calib/sim_port` housing (the bound with its in-water pinhole approximation).
"""

from __future__ import annotations

import argparse
import math
import time
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import numpy as np

CONDITIONS = ("clear", "slightly_turbid", "night", "flat_ports")
BLOCKS = (("position", 2), ("direction", 2), ("end", 1), ("pose6", 6))
CHI2_999 = {1: 10.828, 2: 13.816, 6: 22.458}
ROLL_SIGMA_RAD = math.radians(0.5)
_STATE: dict[str, Any] = {}


def _setup(condition: str, binning: int, fixed: bool = False) -> dict[str, Any]:
    """Renderer and pipeline of a condition (cached per process); fixed: the 0.3 px sigma."""
    key = (condition, binning, fixed)
    if key in _STATE:
        return _STATE[key]
    import cv2

    from pipevision.calib_files import load_stereo
    from pipevision.calib_files.housing import load_housing
    from pipevision.robot import RobotModel
    from pipevision.sim.render.files import DEFAULT_CALIB
    from pipevision.sim.render.renderer import Renderer
    from pipevision.vision.pipeline import Pipeline, PipelineConfig

    cv2.setNumThreads(1)
    robot = RobotModel.load()
    scale = 1.0 if binning == 1 else 0.5
    cfg = PipelineConfig(line_sigma_from_fit=not fixed)
    if condition == "flat_ports":
        port = DEFAULT_CALIB.parent / "sim_port"
        housing = load_housing(port).scaled(scale) if binning == 2 else load_housing(port)
        approx = load_stereo(port).scaled(scale)
        renderer = Renderer(housing.lens_rig(), "clear", robot=robot, housing=housing)
        pipe = Pipeline(approx, cfg, robot=robot, housing=housing)
        rig = approx
    else:
        full = load_stereo(DEFAULT_CALIB)
        renderer = Renderer(full, condition, robot=robot, binning=binning)
        rig = renderer.out_rig
        pipe = Pipeline(rig, cfg, robot=robot)
    _STATE[key] = {"renderer": renderer, "pipeline": pipe, "rig": rig, "robot": robot}
    return _STATE[key]


def _perturbed(g: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Gravity tilted by the IMU's error (sigma ROLL_SIGMA_RAD about each axis across it)."""
    from pipevision.vision.pose.axis_basis import perpendicular_basis

    g = g / np.linalg.norm(g)
    B = perpendicular_basis(g)
    return g + B @ rng.normal(scale=ROLL_SIGMA_RAD, size=2)


def _scene_job(args: tuple[str, int, int, int, bool]) -> list[dict[str, Any]]:
    """All noise draws of one scene: per detected pair, the errors, NEES and bounds per block."""
    from pipevision.sim.render.scenario import ScenarioConfig, random_scene
    from pipevision.vision.frame import StereoFrame

    condition, index, draws, binning, fixed = args
    st = _setup(condition, binning, fixed)
    r, pipe = st["renderer"], st["pipeline"]
    seed = 7919 * (CONDITIONS.index(condition) + 1) + index
    rng = np.random.default_rng(seed)
    scene = random_scene(rng, st["robot"].T_vehicle_cam, cfg=ScenarioConfig(range_m=(1.0, 2.5)))
    out, bound = [], None
    for k in range(draws):
        pair = r.render(scene, 1000 * seed + k)
        truth = pair.truth.pipes[0]
        g_true = pair.truth.gravity_cam
        frame = StereoFrame(
            pair.left, pair.right, k, q_arm=scene.q_arm, gravity_cam=_perturbed(g_true, rng)
        )
        det = pipe.process(frame)
        if not det.detected or det.cov_axis is None:
            out.append({"detected": False})
            continue
        if bound is None:
            bound = scene_bound(st["rig"], r, pair, truth, det)
        out.append(_errors(det, truth, g_true, bound) | {"ms": det.times_ms["total"]})
    return out


def _grey_sigma(g: np.ndarray, cond: Any, binning: int) -> np.ndarray:
    """The renderer's noise [grey level] at 8-bit grey g: shot + read noise through the gamma."""
    x = np.clip((np.asarray(g, float) / 255.0) ** 2.2, 1e-4, 1.0)
    full_well = cond.full_well_e * (4.0 if binning == 2 else 1.0)
    sig_lin = np.sqrt(x / full_well + cond.read_noise**2)
    return np.sqrt((255.0 / 2.2 * x ** (1 / 2.2 - 1) * sig_lin) ** 2 + 1.0 / 12.0)


def _edge(rig: Any, right: bool, line: np.ndarray, ends_px: np.ndarray, img: np.ndarray,
          cond: Any, binning: int, blur: float) -> Any:  # fmt: skip
    """The `EdgeLine` of a true line: its visible extent, its SNR measured on the image."""
    from pipevision.vision.pose.cramer_rao import EdgeLine

    cam = rig.right if right else rig.left
    m = line[:2] / np.hypot(*line[:2])
    along = np.array([-m[1], m[0]])
    foot = ends_px - (ends_px @ line[:2] + line[2])[:, None] * m
    t = np.sort(foot @ along)
    x0 = foot[0] - (foot[0] @ along) * along
    ts = np.linspace(t[0], t[1], 200)
    pts = x0 + ts[:, None] * along
    h, w = img.shape[:2]
    inside = (pts[:, 0] > 3) & (pts[:, 0] < w - 4) & (pts[:, 1] > 3) & (pts[:, 1] < h - 4)
    if inside.sum() < 10:
        return None
    ts = ts[inside]
    off = 2.0 * blur + 1.5
    snr2 = 0.0
    a_in = np.rint(x0 + ts[:, None] * along + off * m).astype(int)
    a_out = np.rint(x0 + ts[:, None] * along - off * m).astype(int)
    ok = (a_in.min(axis=1) >= 0) & (a_in[:, 0] < w) & (a_in[:, 1] < h)
    ok &= (a_out.min(axis=1) >= 0) & (a_out[:, 0] < w) & (a_out[:, 1] < h)
    g_in = img[a_in[ok, 1], a_in[ok, 0]].astype(float)  # (n, 3); the lens' distortion is small
    g_out = img[a_out[ok, 1], a_out[ok, 0]].astype(float)
    for c in range(3):
        A = float(np.median(g_in[:, c]) - np.median(g_out[:, c]))
        sig = float(_grey_sigma(0.5 * (np.median(g_in[:, c]) + np.median(g_out[:, c])), cond,
                                binning))  # fmt: skip
        snr2 += (A / sig) ** 2
    T = rig.T_left_right if right else np.eye(4)
    mid = x0 + 0.5 * (ts[0] + ts[-1]) * along
    return EdgeLine(line, mid, float(ts[-1] - ts[0]), math.sqrt(max(snr2, 1e-6)), blur, cam.K, T)


def scene_bound(rig: Any, renderer: Any, pair: Any, truth: Any, det: Any) -> tuple[Any, Any]:
    """(bound (6, 6) on [point; direction], bound on the end along the axis or None)."""
    from pipevision.vision.pose.cramer_rao import axis_bound
    from pipevision.vision.pose.true_lines import (
        axis_in_camera,
        true_limb_lines,
        true_terminal_line,
    )

    cond, binning = renderer.condition, renderer.binning
    scale = 0.5 if binning == 2 else 1.0
    rng_m = float(np.linalg.norm(truth.axis_point))
    blur = math.sqrt(
        (cond.psf_sigma_px * scale) ** 2 + (cond.blur_px_per_m * scale * rng_m) ** 2 + 1.0 / 12
    )
    limbs, terms = [], []
    i_end = None
    if det.end is not None:
        i_end = int(np.argmin([np.linalg.norm(det.end.point - e) for e in truth.end_points]))
    for right, img in ((False, pair.left), (True, pair.right)):
        cam = rig.right if right else rig.left
        T_x_cam = rig.T_right_left if right else np.eye(4)
        p, d = axis_in_camera(T_x_cam, truth.axis_point, truth.axis_dir)
        ends = np.array([T_x_cam[:3, :3] @ e + T_x_cam[:3, 3] for e in truth.end_points])
        ends_px = (ends @ cam.K.T)[:, :2] / (ends @ cam.K.T)[:, 2:]
        for line in true_limb_lines(cam.K, p, d, truth.radius):
            e = _edge(rig, right, line, ends_px, img, cond, binning, blur)
            if e is not None:
                limbs.append(e)
        if i_end is not None:
            out = ends[i_end] - ends[1 - i_end]
            t_line = true_terminal_line(cam.K, ends[i_end], out, truth.radius)
            width = 2.0 * truth.radius * cam.fx / ends[i_end][2]
            m = t_line[:2] / np.hypot(*t_line[:2])
            c_px = ends_px[i_end] - (ends_px[i_end] @ t_line[:2] + t_line[2]) * m
            span = np.array([c_px - 0.5 * width * np.array([-m[1], m[0]]),
                             c_px + 0.5 * width * np.array([-m[1], m[0]])])  # fmt: skip
            e = _edge(rig, right, t_line, span, img, cond, binning, blur)
            if e is not None:
                terms.append(e)
    if len(limbs) < 2:
        return np.full((6, 6), np.nan), None
    b = axis_bound(limbs, truth.axis_point, truth.axis_dir, truth.radius, terms or None)
    return b.axis.cov, b.var_end_along


def _errors(det: Any, truth: Any, g_true: np.ndarray, bound: Any) -> dict[str, Any]:
    """Per block: NEES, squared error and the bound's trace for one detection."""
    from scipy.spatial.transform import Rotation

    from pipevision.transforms import frame_from_axis_and_gravity
    from pipevision.vision.pose.axis_basis import perpendicular_basis

    d_t = truth.axis_dir
    d = np.asarray(det.to_json()["axis_dir"], float) if det.end is None else det.end.direction
    sign = 1.0 if d @ d_t >= 0 else -1.0
    d_t = sign * d_t
    B = perpendicular_basis(d_t)
    C = det.cov_axis
    res: dict[str, Any] = {"detected": True}

    def block(name: str, e: np.ndarray, cov: np.ndarray, crb: float | None) -> None:
        e = np.atleast_1d(e)
        cov = np.atleast_2d(cov)
        res[name] = {
            "nees": float(e @ np.linalg.solve(cov, e)),
            "sq": float(e @ e),
            "crb": crb,
        }

    w = det.axis_point - truth.axis_point
    crb_axis, var_end = bound
    block("position", B.T @ w, B.T @ C[:3, :3] @ B, _trace(B, crb_axis[:3, :3]))
    block("direction", B.T @ (d - d_t), B.T @ C[3:, 3:] @ B, _trace(B, crb_axis[3:, 3:]))
    if det.end is not None:
        i = int(np.argmin([np.linalg.norm(det.end.point - e) for e in truth.end_points]))
        e_end = float(d_t @ (det.end.point - truth.end_points[i]))
        block("end", np.array([e_end]), np.array([[d_t @ C[:3, :3] @ d_t]]), var_end)
        if det.covariance is not None and det.T_cam_pipe is not None:
            R_t = frame_from_axis_and_gravity(d_t, g_true / np.linalg.norm(g_true))
            T = det.T_cam_pipe
            e6 = np.concatenate(
                [T[:3, 3] - truth.axis_point, Rotation.from_matrix(T[:3, :3] @ R_t.T).as_rotvec()]
            )
            block("pose6", e6, det.covariance, None)
    return res


def _trace(B: np.ndarray, cov3: np.ndarray) -> float:
    return float(np.trace(B.T @ cov3 @ B))


def _table(results: dict[str, list[dict[str, Any]]]) -> list[str]:
    head = "condition        block      DOF    n  mean NEES  median  > 99.9%   RMS err    CRB ratio"
    lines = [head, "-" * len(head)]
    for cond, res in results.items():
        det = [r for r in res if r.get("detected")]
        for name, k in BLOCKS:
            rows = [r[name] for r in det if name in r]
            if not rows:
                continue
            nees = np.array([x["nees"] for x in rows])
            rms = math.sqrt(float(np.mean([x["sq"] for x in rows])))
            crbs = [x["crb"] for x in rows if x["crb"] is not None]
            ratio = f"{rms / math.sqrt(float(np.mean(crbs))):9.2f}" if crbs else "        -"
            unit = "mrad" if name == "direction" else "mm"
            scale = 1e3
            lines.append(
                f"{cond:16s} {name:10s} {k:3d} {len(rows):4d}  {nees.mean():9.2f}  "
                f"{np.median(nees):6.2f}  {100 * np.mean(nees > CHI2_999[k]):6.1f}%  "
                f"{rms * scale:7.3f} {unit:4s} {ratio}"
            )
        ms = np.median([r["ms"] for r in det]) if det else float("nan")
        lines.append(f"{cond:16s} detected {len(det)}/{len(res)}, median {ms:.1f} ms per pair")
    lines.append(
        "NEES targets: mean 1.4-2.8 (2 DOF), 4.2-8.4 (6 DOF), < 2% above the chi-square 99.9% "
        "point; pose6 RMS mixes m and rad"
    )
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", type=int, default=40, help="scenes per condition")
    parser.add_argument("--draws", type=int, default=5, help="noise draws per scene")
    parser.add_argument("--quick", action="store_true", help="4 scenes x 2 draws (a test)")
    parser.add_argument("--conditions", default=",".join(CONDITIONS))
    parser.add_argument("--binning", type=int, choices=(1, 2), default=2)
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument(
        "--fixed-sigma", action="store_true",
        help="every line at PipelineConfig.line_sigma_px (0.3 px), as before issue 26",
    )  # fmt: skip
    args = parser.parse_args()
    if args.quick:
        args.scenes, args.draws = 4, 2
    conds = args.conditions.split(",")
    unknown = set(conds) - set(CONDITIONS)
    if unknown:
        parser.error(f"unknown conditions {sorted(unknown)}; expected some of {CONDITIONS}")
    jobs = [
        (c, i, args.draws, args.binning, args.fixed_sigma)
        for c in conds
        for i in range(args.scenes)
    ]
    t0 = time.perf_counter()
    if args.workers > 1:
        with ProcessPoolExecutor(args.workers) as pool:
            flat = list(pool.map(_scene_job, jobs))
    else:
        flat = [_scene_job(j) for j in jobs]
    results = {c: [] for c in conds}  # type: dict[str, list[dict[str, Any]]]
    for job, res in zip(jobs, flat, strict=True):
        results[job[0]] += res
    res_txt = "646x482 (binned 2x2)" if args.binning == 2 else "1292x964"
    print(
        f"{args.scenes} scenes x {args.draws} noise draws per condition, {res_txt}, "
        f"{time.perf_counter() - t0:.0f} s"
        + (", fixed 0.3 px line sigma" if args.fixed_sigma else ", sigmas from each line's fit")
    )
    print("\n".join(_table(results)))


if __name__ == "__main__":
    main()
