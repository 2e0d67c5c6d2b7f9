"""Benchmark: any pipe, not only the yellow one (issue 25), and no pipe where there is none.

Three tables, printed as Markdown (and written to --out):

1. Found: per pipe colour (`materials.PIPE_COLOURS`), per water (clear, slightly turbid, night)
   and floor (tiles; ripples = sand with ripples in relief), N seeded scenes each, the pipe is
   found when `Pipeline.process` with the DEFAULT settings (`PipelineConfig()`) returns an axis
   within 1 deg of the true axis and passing within 2 cm of the true mid-pipe point. Scenes are
   `scenario.random_scene` with the arm stowed; seed k of a floor is the same geometry for every
   colour and water, so a column compares colours on the same scenes.
2. False detections: pipe-free pairs (floors of tiles, flat sand and ripples; rocks; cables and
   ropes; vehicle parts; clear, very turbid and night water), any axis counts.
3. Time per pair of each ROI mode (`RoiConfig.mode`: colour, shape, auto) on the same frames, as a
   ratio to the colour ROI. Without a `mode` field in RoiConfig only the colour path is reported.
4. Tracked mode: short sequences (yellow, black and grey pipes; the vehicle moves 1 cm a frame)
   through a tracking pipeline per ROI mode: how many frames were tracked, and their time as a
   ratio to the per-frame detection of the same mode on the same frames.

Resolution: the rig's 2x2-binned camera (646x482 from calib/sim; `--binning 1` for 1292x964), so
that the full run (480 + 64 pairs) stays under about 15 minutes on one core (renders about
0.5 s a pair). One process; OpenCV on one thread. Times are wall clock: a busy machine inflates
them, the ratios less.

Usage:
    .venv/bin/python tools/bench_any_pipe.py [--n 10] [--n-free 64] [--out table.md]
    .venv/bin/python tools/bench_any_pipe.py --quick --out /tmp/any_pipe.md   # the test's run
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from collections import Counter, defaultdict
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pipevision.calib_files import load_stereo  # noqa: E402
from pipevision.robot import RobotModel  # noqa: E402
from pipevision.sim.render.files import DEFAULT_CALIB  # noqa: E402
from pipevision.sim.render.materials import PIPE_COLOURS  # noqa: E402
from pipevision.sim.render.renderer import Renderer  # noqa: E402
from pipevision.sim.render.scenario import ScenarioConfig, random_scene  # noqa: E402
from pipevision.vision.frame import StereoFrame  # noqa: E402
from pipevision.vision.image.detect2d import Detect2DConfig  # noqa: E402
from pipevision.vision.image.roi import RoiConfig  # noqa: E402
from pipevision.vision.line_tracking import LineTrackingConfig  # noqa: E402
from pipevision.vision.pipeline import Pipeline, PipelineConfig  # noqa: E402

WATERS = ("clear", "slightly_turbid", "night")
FLOORS = ("tiles", "ripples")
MAX_ANGLE_DEG = 1.0
MAX_DIST_M = 0.02
# Pipe-free scenes, cycled: (name, water, floor, rocks, cables, parts).
FREE_KINDS = (
    ("tiles", "clear", "tiles", 0, 0, 0),
    ("sand ripples", "clear", "ripples", 0, 0, 0),
    ("rocks on sand, night", "night", "sand", 5, 0, 0),
    ("cables and ropes", "clear", "tiles", 0, 3, 0),
    ("very turbid water", "very_turbid", "tiles", 0, 0, 0),
    ("rocks, ropes, a part; turbid", "slightly_turbid", "ripples", 3, 2, 1),
    ("vehicle parts", "clear", "tiles", 0, 0, 2),
    ("ropes and rocks, night", "night", "ripples", 2, 2, 0),
)


def pipe_free_scene(seed: int, T_vehicle_cam: np.ndarray):
    """(scene, water, kind) of pipe-free pair `seed` (5000 + i: kind i mod 8 of FREE_KINDS)."""
    name, water, floor, rocks, cables, parts = FREE_KINDS[(seed - 5000) % len(FREE_KINDS)]
    cfg = ScenarioConfig(floor_kind=floor, with_pipe=False, rocks=rocks, cables=cables, parts=parts)
    return random_scene(np.random.default_rng(seed), T_vehicle_cam, cfg=cfg), water, name


def roi_modes() -> tuple[tuple[str, ...], str]:
    """The ROI modes to time and the default one; ("colour",) when RoiConfig has no `mode`."""
    fields = {f.name for f in dataclasses.fields(RoiConfig)}
    if "mode" not in fields:
        return ("colour",), "colour"
    return ("colour", "shape", "auto"), str(RoiConfig().mode)  # type: ignore[attr-defined]


def pipelines(rig, robot, modes: tuple[str, ...], track: bool = False) -> dict[str, Pipeline]:
    """One pipeline per ROI mode, all other settings the defaults (track: line tracking on)."""
    tracking = LineTrackingConfig(enabled=track)
    if modes == ("colour",):
        return {"colour": Pipeline(rig, PipelineConfig(line_tracking=tracking), robot=robot)}
    out = {}
    for mode in modes:
        roi = dataclasses.replace(RoiConfig(), mode=mode)  # type: ignore[call-arg]
        d2 = dataclasses.replace(Detect2DConfig(), roi=roi)
        out[mode] = Pipeline(rig, PipelineConfig(detect2d=d2, line_tracking=tracking), robot=robot)
    return out


def tracked_sequences(renderer: Renderer, robot, modes, colours, n_frames: int) -> list[dict]:
    """Per mode and colour: a sequence of n_frames, the vehicle moving 1 cm a frame along its x.

    Each frame is run by a tracking pipeline (a fresh one per sequence) and by the per-frame
    detection of the same mode; the records hold both times and the tracker's mode per frame.
    """
    out = []
    detect = pipelines(renderer.out_rig, robot, modes)
    for colour in colours:
        cfg = ScenarioConfig(pipe_colour=colour)
        scene = random_scene(np.random.default_rng(7), robot.T_vehicle_cam, cfg=cfg)
        pairs = []
        for j in range(n_frames):
            T = scene.T_world_vehicle.copy()
            T[:3, 3] += T[:3, 0] * 0.01 * j
            moved = dataclasses.replace(scene, T_world_vehicle=T)
            pairs.append((renderer.render(moved, j), T @ robot.T_vehicle_cam))
        trackers = pipelines(renderer.out_rig, robot, modes, track=True)  # fresh per sequence
        for mode in modes:
            tracker = trackers[mode]
            for j, (pair, T_world_cam) in enumerate(pairs):
                frame = StereoFrame(
                    pair.left, pair.right, j * 100_000_000, q_arm=scene.q_arm,
                    gravity_cam=pair.truth.gravity_cam, seq=j, T_world_cam=T_world_cam,
                )  # fmt: skip
                t0 = time.perf_counter()
                det = tracker.process(frame)
                t1 = time.perf_counter()
                detect[mode].process(frame)
                t2 = time.perf_counter()
                out.append({"mode": mode, "colour": colour, "frame": j, "how": det.mode,
                            "found": det.detected, "track_ms": (t1 - t0) * 1e3,
                            "detect_ms": (t2 - t1) * 1e3})  # fmt: skip
    return out


def axis_errors(det, pipe_truth) -> tuple[float, float]:
    """(angle [deg], distance [m]) of the detected axis from the true one (at mid-pipe)."""
    u = det.axis.direction / np.linalg.norm(det.axis.direction)
    angle = float(np.degrees(np.arccos(min(1.0, abs(float(u @ pipe_truth.axis_dir))))))
    w = pipe_truth.axis_point - det.axis.point
    return angle, float(np.linalg.norm(w - (w @ u) * u))


def run_pair(pipes: dict[str, Pipeline], pair, scene, seq: int) -> dict:
    """Every mode's detection and time on one rendered pair."""
    frame = StereoFrame(
        pair.left, pair.right, seq, q_arm=scene.q_arm, gravity_cam=pair.truth.gravity_cam, seq=seq
    )
    rec: dict = {"ms": {}, "found": {}, "detected": {}, "stage": {}}
    for mode, pipeline in pipes.items():
        t0 = time.perf_counter()
        det = pipeline.process(frame)
        rec["ms"][mode] = (time.perf_counter() - t0) * 1e3
        rec["detected"][mode] = det.detected
        rec["stage"][mode] = det.failed_stage or "ok"
        ok = False
        if det.detected and pair.truth.pipes:
            angle, dist = axis_errors(det, pair.truth.pipes[0])
            ok = angle < MAX_ANGLE_DEG and dist < MAX_DIST_M
            if not ok:
                rec["stage"][mode] = "accuracy"
        rec["found"][mode] = ok
    return rec


def run(args: argparse.Namespace) -> dict:
    """Render and detect every pair; the records of the tables."""
    cv2.setNumThreads(1)
    rig = load_stereo(DEFAULT_CALIB)
    robot = RobotModel.load()
    modes, default = roi_modes()
    renderers: dict[str, Renderer] = {}

    def renderer(water: str) -> Renderer:
        if water not in renderers:
            renderers[water] = Renderer(rig, water, robot=robot, binning=args.binning)
        return renderers[water]

    out_rig = renderer("clear").out_rig
    pipes = pipelines(out_rig, robot, modes)
    # Warm the caches (undistortion tables, arm model, numba kernels) on a pair not counted.
    warm = random_scene(np.random.default_rng(999), robot.T_vehicle_cam, cfg=ScenarioConfig())
    run_pair(pipes, renderer("clear").render(warm, 0), warm, 0)
    colours = args.colours or tuple(PIPE_COLOURS)
    records: dict = {"pipe": [], "free": [], "modes": modes, "default": default}
    records["material"] = args.material
    t_start, t_render = time.perf_counter(), 0.0
    for fi, floor in enumerate(args.floors):
        for k in range(args.n):
            seed = 1000 * fi + k
            for colour in colours:
                cfg = ScenarioConfig(
                    floor_kind=floor, pipe_colour=colour, pipe_material=args.material
                )
                scene = random_scene(np.random.default_rng(seed), robot.T_vehicle_cam, cfg=cfg)
                for water in args.waters:
                    t0 = time.perf_counter()
                    pair = renderer(water).render(scene, seed)
                    t_render += time.perf_counter() - t0
                    rec = run_pair(pipes, pair, scene, seed)
                    rec.update(colour=colour, water=water, floor=floor, seed=seed)
                    records["pipe"].append(rec)
    for i in range(args.n_free):
        seed = 5000 + i
        scene, water, name = pipe_free_scene(seed, robot.T_vehicle_cam)
        t0 = time.perf_counter()
        pair = renderer(water).render(scene, seed)
        t_render += time.perf_counter() - t0
        rec = run_pair(pipes, pair, scene, seed)
        rec.update(kind=name, water=water, seed=seed)
        records["free"].append(rec)
    seq_colours = ("yellow",) if args.quick else ("yellow", "black", "grey")
    records["tracked"] = tracked_sequences(
        renderer("clear"), robot, modes, seq_colours, args.seq_frames
    )
    records["wall_s"] = time.perf_counter() - t_start
    records["render_s"] = t_render
    records["size"] = f"{out_rig.left.width}x{out_rig.left.height}"
    return records


def tables(records: dict) -> str:
    """The three Markdown tables."""
    modes, default = records["modes"], records["default"]
    pipe, free = records["pipe"], records["free"]
    cols = list(dict.fromkeys((r["water"], r["floor"]) for r in pipe))
    colours = list(dict.fromkeys(r["colour"] for r in pipe))
    n_scenes = len(pipe) // max(len(cols) * len(colours), 1)
    lines = [
        f"Found within {MAX_ANGLE_DEG:g} deg and {MAX_DIST_M * 100:g} cm, default settings "
        f"(roi.mode {default}), {records['material']} pipes, {n_scenes} scenes per cell, "
        f"{records['size']}:",
        "",
        "| pipe | " + " | ".join(f"{w} / {f}" for w, f in cols) + " | all | misses (stage) |",
        "|---|" + "---|" * (len(cols) + 2),
    ]
    for colour in colours:
        rs = [r for r in pipe if r["colour"] == colour]
        cells = []
        for w, f in cols:
            c = [r for r in rs if r["water"] == w and r["floor"] == f]
            cells.append(f"{sum(r['found'][default] for r in c)}/{len(c)}")
        misses = Counter(r["stage"][default] for r in rs if not r["found"][default])
        why = ", ".join(f"{s} {n}" for s, n in misses.most_common(3)) or "-"
        total = f"{sum(r['found'][default] for r in rs)}/{len(rs)}"
        lines.append(f"| {colour} | " + " | ".join(cells) + f" | {total} | {why} |")
    lines += ["", f"False detections on pipe-free pairs (roi.mode {default}):", ""]
    lines += ["| scene | water | pairs | false detections |", "|---|---|---|---|"]
    by_kind: dict[tuple[str, str], list[dict]] = defaultdict(list)
    for r in free:
        by_kind[(r["kind"], r["water"])].append(r)
    for (kind, water), rs in by_kind.items():
        lines.append(
            f"| {kind} | {water} | {len(rs)} | {sum(r['detected'][default] for r in rs)} |"
        )
    n_false = sum(r["detected"][default] for r in free)
    lines.append(f"| all | | {len(free)} | {n_false} |")
    seeds = [str(r["seed"]) for r in free if r["detected"][default]]
    if seeds:
        lines += [
            "",
            f"False detections at seeds {', '.join(seeds)} "
            "(`pipe_free_scene(seed, ...)`, rendered with noise seed = seed).",
        ]
    lines += ["", "Time per pair by ROI mode, the same frames (pipe and pipe-free):", ""]
    lines += [
        "| roi.mode | median [ms] | mean [ms] | ratio to colour | found | false detections |",
        "|---|---|---|---|---|---|",
    ]
    allr = pipe + free
    base = np.mean([r["ms"]["colour"] for r in allr]) if allr else float("nan")
    for mode in modes:
        ms = [r["ms"][mode] for r in allr]
        found = sum(r["found"][mode] for r in pipe)
        fd = sum(r["detected"][mode] for r in free)
        lines.append(
            f"| {mode} | {np.median(ms):.1f} | {np.mean(ms):.1f} | {np.mean(ms) / base:.2f} "
            f"| {found}/{len(pipe)} | {fd}/{len(free)} |"
        )
    if modes == ("colour",):
        lines += ["", "(RoiConfig has no `mode` field: only the colour path is timed.)"]
    lines += _tracked_table(records.get("tracked", []))
    lines += [
        "",
        f"{len(allr)} pairs in {records['wall_s']:.0f} s on one core "
        f"({records['render_s']:.0f} s of it rendering).",
    ]
    return "\n".join(lines) + "\n"


def _tracked_table(tracked: list[dict]) -> list[str]:
    """The tracked mode: per ROI mode and colour, tracked frames and their time vs detection."""
    if not tracked:
        return []
    n = max(r["frame"] for r in tracked) + 1
    lines = [
        "",
        f"Tracked sequences ({n} frames, clear water, tiles; the vehicle moves 1 cm a frame):",
        "",
    ]
    lines += [
        "| roi.mode | pipe | found | tracked frames | tracked [ms] | per-frame detection [ms] "
        "| ratio |",
        "|---|---|---|---|---|---|---|",
    ]
    for key in dict.fromkeys((r["mode"], r["colour"]) for r in tracked):
        rs = [r for r in tracked if (r["mode"], r["colour"]) == key]
        tr = [r for r in rs if r["how"] == "track"]
        found = sum(r["found"] for r in rs)
        if tr:
            t_ms = float(np.mean([r["track_ms"] for r in tr]))
            d_ms = float(np.mean([r["detect_ms"] for r in tr]))
            cells = f"{t_ms:.1f} | {d_ms:.1f} | {t_ms / d_ms:.2f}"
        else:
            cells = "- | - | -"
        lines.append(f"| {key[0]} | {key[1]} | {found}/{len(rs)} | {len(tr)}/{len(rs)} | {cells} |")
    return lines


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    """The command line (see the module docstring)."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--n", type=int, default=10, help="scenes per colour, water and floor")
    p.add_argument("--n-free", type=int, default=64, help="pipe-free pairs")
    p.add_argument("--colours", nargs="+", default=None, help="pipe colours (default: all)")
    p.add_argument("--waters", nargs="+", default=list(WATERS), help="water conditions")
    p.add_argument("--floors", nargs="+", default=list(FLOORS), help="floors of the pipe scenes")
    p.add_argument("--seq-frames", type=int, default=12, help="frames per tracked sequence")
    p.add_argument("--material", default="matte", help="the pipes' finish (PIPE_MATERIALS)")
    p.add_argument("--binning", type=int, default=2, choices=(1, 2), help="2: 646x482")
    p.add_argument("--quick", action="store_true", help="1 scene per cell, clear water, tiles")
    p.add_argument("--out", type=Path, default=None, help="write the tables to this file")
    args = p.parse_args(argv)
    if args.quick:
        args.n, args.n_free, args.waters, args.floors = 1, len(FREE_KINDS), ["clear"], ["tiles"]
        args.seq_frames = 4
    return args


def main(argv: list[str] | None = None) -> None:
    """Run the benchmark and print (and write) the tables."""
    args = parse_args(argv)
    text = tables(run(args))
    print(text)
    if args.out is not None:
        args.out.write_text(text)


if __name__ == "__main__":
    main()
