"""Benchmark the tracking mode against per-frame detection on a rendered approach.

    .venv/bin/python tools/bench_tracking.py [--n 40] [--scale 1.0] [--cache FILE]

1. Renders an approach (`pipevision.sim.render.approach`: the camera moves ~1 cm and 0.2 deg per
   frame, 1292x964, the arm stowed in the first half and reaching into view in the second), the
   same approach with the arm moving (every joint 0.003 rad per frame, as in every grasp: the arm
   mask is recomputed every frame), and the same camera path without the pipe for the frames the
   loss and false-track runs need.
2. Runs every sequence through two (three with odometry) pipelines in the same process, frame by
   frame in alternating order, OpenCV at one thread: "detect" (per-frame detection), "track"
   (constant velocity in the image), "track+odom" (the camera motion from `T_world_cam`).
3. Prints per mode: ms per pair (median, p95 of `times_ms.total`; the median over the tracked
   frames only), the ratio to per-frame detection in the same run, the fraction of frames whose
   axis is within 1 deg and 2 cm of the truth, the frames until the pipe is found again after
   it left the view for `--loss` frames, false detections on pipe-free frames, and the stream's
   frame -> publish latency (`pipevision.runs.stream_run.run_stream`, tcp://127.0.0.1).

With `--repeats R` the approach and the stream runs are made R times, alternating the modes;
per frame the least time counts (the load of a shared machine only adds time), the stream
latency is that of the run with the least median.

4. The arm: per mode, arm still and arm moving (the two approaches run frame by frame beside
   each other, each by pipelines of its own), the median ms per pair (wall and CPU,
   `time.process_time`) over the tracked frames and the arm mask's ms per pair (wall); and, on
   the same moving-arm frames in the same run, the plain reference detector (`plain_detector.py`:
   no arm mask, no ends, no filter). Prints tracked moving / tracked still (issue 29: <= 1.2)
   and tracked moving / plain detector (<= 0.05).
"""

from __future__ import annotations

import argparse
import pickle
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import plain_detector  # noqa: E402

from pipevision.calib_files import load_stereo, save_stereo
from pipevision.io.sources import ListSource
from pipevision.io.stream.poses import PosePublisher
from pipevision.runs.processor_factory import pipeline_processor
from pipevision.runs.stream_run import run_stream
from pipevision.sim.render.approach import ApproachConfig, approach_scenes
from pipevision.sim.render.files import DEFAULT_CALIB
from pipevision.sim.render.renderer import Renderer
from pipevision.vision.frame import StereoFrame
from pipevision.vision.line_tracking import LineTrackingConfig
from pipevision.vision.pipeline import Pipeline, PipelineConfig

MODES = {
    "detect": LineTrackingConfig(enabled=False),
    "track": LineTrackingConfig(enabled=True, use_motion=False),
    "track+odom": LineTrackingConfig(enabled=True, use_motion=True),
}


ARM_STEP_RAD = 0.003  # the moving arm: every joint turns by this per frame


def render(n: int, scale: float, seed: int, cache: Path | None) -> dict[str, Any]:
    """The approach's frames with and without the pipe, and with the arm moving (cached)."""
    if cache is not None and cache.is_file():
        got = pickle.loads(cache.read_bytes())
        if "moving" in got:
            return got
    rig = load_stereo(DEFAULT_CALIB)
    rig = rig if scale == 1.0 else rig.scaled(scale)
    renderer = Renderer(rig, "clear")
    cfg = ApproachConfig(n_frames=n)
    out: dict[str, Any] = {"rig": rig, "period_s": cfg.period_s}
    moving = ApproachConfig(n_frames=n, arm_step_rad=ARM_STEP_RAD)
    for key, pipe, c in (("pipe", True, cfg), ("free", False, cfg), ("moving", True, moving)):
        scenes = approach_scenes(renderer.robot.T_vehicle_cam, seed, c, pipe=pipe)
        frames: list[Any] = []
        for i, sc in enumerate(scenes):
            if not pipe and not n // 3 <= i < n // 3 + 12:
                frames.append(None)  # only these pipe-free frames are used
                continue
            pair = renderer.render(sc, i)
            p = pair.truth.pipes[0] if pair.truth.pipes else None
            truth = None if p is None else (p.axis_point, p.axis_dir)
            frames.append((pair.left, pair.right, sc.q_arm, pair.truth.gravity_cam,
                           pair.truth.T_world_cam, truth))  # fmt: skip
        out[key] = frames
    if cache is not None:
        cache.write_bytes(pickle.dumps(out))
    return out


def stereo_frames(items: list[Any], period_s: float) -> list[StereoFrame]:
    """StereoFrames of rendered items, stamped every period_s."""
    return [
        StereoFrame(
            it[0],
            it[1],
            int(i * period_s * 1e9),
            q_arm=it[2],
            gravity_cam=it[3],
            seq=i,
            source="render",
            T_world_cam=it[4],
        )  # fmt: skip
        for i, it in enumerate(items)
    ]


def _errors(axis: Any, truth: Any) -> dict[str, float]:
    """Angle [deg] and distance [m] of an axis (point, direction) to the true one."""
    u, p = axis.direction, axis.point
    w = truth[0] - p
    return {
        "angle_deg": float(np.degrees(np.arccos(min(1.0, abs(u @ truth[1]))))),
        "dist_m": float(np.linalg.norm(w - (w @ u) * u)),
    }


def run_modes(
    rig: Any,
    frames: list[StereoFrame],
    truths: list[Any],
    repeats: int = 1,
    plain: bool = False,
    other: tuple[list[StereoFrame], list[Any]] | None = None,
) -> dict[str, list[dict]]:
    """Every mode on the frames, interleaved; per frame: mode, ms, cpu, arm ms, detected, errors.

    With `repeats` > 1 the whole sequence runs that many times (fresh pipelines, the same
    results); a frame's wall and CPU times are the least over the runs (the shared machine's
    load only ever adds time). `plain`: the plain reference detector too, interleaved (mode
    "plain"). CPU: `time.process_time`. `other`: a second sequence of as many frames, its
    frame i run beside frame i of this one by pipelines of its own (modes "<mode>:other"):
    the load of the shared machine then weighs on both alike.
    """
    names = list(MODES) + (["plain"] if plain else [])
    if other is not None:
        names += [f"{m}:other" for m in MODES]
    runs: list[dict[str, list[dict]]] = []
    for _ in range(max(1, repeats)):
        pipes = {
            name: Pipeline(rig, PipelineConfig(line_tracking=tc)) for name, tc in MODES.items()
        }
        pipes.update({f"{m}:other": Pipeline(rig, PipelineConfig(line_tracking=MODES[m]))
                      for m in MODES if other is not None})  # fmt: skip
        rows: dict[str, list[dict]] = {name: [] for name in names}
        for i in range(len(frames)):
            order = names if i % 2 == 0 else names[::-1]
            for name in order:
                if name.endswith(":other"):
                    assert other is not None
                    f, truth = other[0][i], other[1][i]
                else:
                    f, truth = frames[i], truths[i]
                if name == "plain":
                    c0, t0 = time.process_time(), time.perf_counter()
                    ax = plain_detector.detect(f.left, f.right, rig)
                    row = {"mode": "plain", "ms": (time.perf_counter() - t0) * 1e3}
                    row.update(cpu=(time.process_time() - c0) * 1e3, arm=0.0)
                    row["detected"] = ax is not None
                    if ax is not None and truth is not None:
                        row.update(_errors(ax, truth))
                    rows[name].append(row)
                    continue
                c0 = time.process_time()
                d = pipes[name].process(f)
                cpu_ms = (time.process_time() - c0) * 1e3
                row = {"mode": d.mode, "ms": d.times_ms["total"], "cpu": cpu_ms}
                row["arm"] = d.times_ms.get("arm_mask", 0.0)
                row["detected"] = d.detected
                if d.detected and truth is not None:
                    row.update(_errors(d.axis, truth))
                rows[name].append(row)
        runs.append(rows)
    out = runs[0]
    for name in names:
        for i, row in enumerate(out[name]):
            row["ms"] = min(r[name][i]["ms"] for r in runs)
            row["cpu"] = min(r[name][i]["cpu"] for r in runs)
            row["arm"] = min(r[name][i]["arm"] for r in runs)
    return out


def stream_latency(rig: Any, frames: list[StereoFrame], tracking: bool) -> tuple[float, float]:
    """Median and p95 frame -> publish latency [ms] of `run_stream` over the frames."""
    with tempfile.TemporaryDirectory() as tmp:
        save_stereo(rig, tmp)
        process = pipeline_processor(Path(tmp), tracking=tracking)
        with PosePublisher("tcp://127.0.0.1:*") as pub:
            s = run_stream(ListSource(frames), process, pub)
    return s.latency_median_s * 1e3, s.latency_p95_s * 1e3


def main(argv: list[str] | None = None) -> int:
    """Render, run, print the table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=40, help="frames of the approach")
    ap.add_argument("--scale", type=float, default=1.0, help="image scale of calib/sim")
    ap.add_argument("--seed", type=int, default=0, help="scene seed")
    ap.add_argument("--loss", type=int, default=3, help="frames without the pipe (induced loss)")
    ap.add_argument("--cache", type=Path, default=None, help="pickle of the renders (reused)")
    ap.add_argument(
        "--repeats", type=int, default=1, help="approach runs; per frame the least time counts"
    )
    args = ap.parse_args(argv)
    cv2.setNumThreads(1)
    t = time.perf_counter()
    data = render(args.n, args.scale, args.seed, args.cache)
    rig, period = data["rig"], data["period_s"]
    print(f"rendered in {time.perf_counter() - t:.0f} s; {rig.left.width}x{rig.left.height}")
    pipe = data["pipe"]
    n = len(pipe)
    k0 = n // 3 + 4  # the pipe leaves here for args.loss frames
    loss_items = [data["free"][i] if k0 <= i < k0 + args.loss else it for i, it in enumerate(pipe)]
    free_range = range(n // 3, n // 3 + 12)
    free_items = [pipe[i] for i in range(n // 3)] + [data["free"][i] for i in free_range]
    moving = data["moving"]
    both = run_modes(
        rig,
        stereo_frames(moving, period),
        [it[5] for it in moving],
        args.repeats,
        plain=True,
        other=(stereo_frames(pipe, period), [it[5] for it in pipe]),
    )  # the arm moving and still, frame by frame beside each other
    runs = {
        "approach": {m: both[f"{m}:other"] for m in MODES},
        "loss": run_modes(rig, stereo_frames(loss_items, period), [it[5] for it in loss_items]),
        "free": run_modes(rig, stereo_frames(free_items, period), [it[5] for it in free_items]),
    }
    runs["moving"] = {m: both[m] for m in [*MODES, "plain"]}
    frames = stereo_frames(pipe, period)
    lat: dict[str, tuple[float, float]] = {}
    for _ in range(max(1, args.repeats)):  # alternating; per mode the run of least median
        for m in ("detect", "track"):
            got = stream_latency(rig, frames, m != "detect")
            lat[m] = min(lat.get(m, got), got)
    base = float(np.median([r["ms"] for r in runs["approach"]["detect"]]))
    base_cpu = float(np.median([r["cpu"] for r in runs["approach"]["detect"]]))
    print(
        f"\n{n} frames ({args.repeats} runs, per frame the least time), loss of {args.loss} "
        f"frames at {k0}, {len(free_range)} pipe-free frames"
    )
    print(
        "| mode | ms per pair, median / p95 | tracked frames: median ms | ratio to detect "
        "(all / tracked) | CPU ms per pair, median (ratio) | frames tracked | "
        "within 1 deg and 2 cm | recovery after the loss "
        "[frames] | false detections on pipe-free frames | stream latency median / p95 [ms] |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    for m in MODES:
        rows = runs["approach"][m]
        ms = np.array([r["ms"] for r in rows])
        tr = [r["ms"] for r in rows if r["mode"] == "track"]
        tr_med = float(np.median(tr)) if tr else float("nan")
        ok = sum(1 for r in rows if r.get("angle_deg", 99) <= 1.0 and r.get("dist_m", 9) <= 0.02)
        after = [r["detected"] for r in runs["loss"][m][k0 + args.loss :]]
        rec = after.index(True) if True in after else -1
        false = sum(r["detected"] for r in runs["free"][m][n // 3 :])
        ls = f"{lat[m][0]:.1f} / {lat[m][1]:.1f}" if m in lat else "-"
        cpu = float(np.median([r["cpu"] for r in rows]))
        print(
            f"| {m} | {np.median(ms):.1f} / {np.percentile(ms, 95):.1f} | {tr_med:.1f} | "
            f"{np.median(ms) / base:.2f} / {tr_med / base:.2f} | "
            f"{cpu:.1f} ({cpu / base_cpu:.2f}) | {len(tr)}/{n} | "
            f"{ok / n:.1%} ({ok}/{n}) | {rec} | {false}/{len(free_range)} | {ls} |"
        )
    arm_table(runs["approach"], runs["moving"], n)
    return 0


def _tracked(rows: list[dict], key: str) -> float:
    """The median of `key` over the tracked frames (all frames of the plain detector)."""
    got = [r[key] for r in rows if r["mode"] in ("track", "plain")]
    return float(np.median(got)) if got else float("nan")


def arm_table(still: dict[str, list[dict]], moving: dict[str, list[dict]], n: int) -> None:
    """Arm still against arm moving (every joint 0.003 rad per frame), and the plain detector."""
    print(
        f"\narm still / arm moving ({ARM_STEP_RAD} rad per joint per frame), {n} frames each; "
        "medians over the tracked frames (detect: all frames; plain: all, the moving-arm frames)"
    )
    print(
        "| mode | arm | ms per pair (wall) | CPU ms per pair | arm mask ms per pair | "
        "frames tracked | within 1 deg and 2 cm |"
    )
    print("|---|---|---|---|---|---|---|")
    for m in [*MODES, "plain"]:
        for arm, runs in (("still", still), ("moving", moving)):
            if m not in runs:
                continue
            rows = runs[m]
            key = [r for r in rows if r["mode"] in ("track", "plain")] if m != "detect" else rows
            ms, cpu = (float(np.median([r[k] for r in key])) if key else float("nan")
                       for k in ("ms", "cpu"))  # fmt: skip
            armv = float(np.median([r["arm"] for r in key])) if key else float("nan")
            tr = sum(r["mode"] == "track" for r in rows)
            ok = sum(1 for r in rows if r.get("angle_deg", 99) <= 1 and r.get("dist_m", 9) <= 0.02)
            print(f"| {m} | {arm} | {ms:.2f} | {cpu:.2f} | {armv:.2f} | {tr}/{n} | {ok}/{n} |")
    for m in ("track", "track+odom"):
        w_s, w_m = _tracked(still[m], "ms"), _tracked(moving[m], "ms")
        c_s, c_m = _tracked(still[m], "cpu"), _tracked(moving[m], "cpu")
        w_p, c_p = _tracked(moving["plain"], "ms"), _tracked(moving["plain"], "cpu")
        print(
            f"{m}: tracked moving / tracked still {w_m / w_s:.2f} wall, {c_m / c_s:.2f} CPU "
            f"(issue 29: <= 1.2); tracked moving / plain detector {w_m / w_p:.3f} wall, "
            f"{c_m / c_p:.3f} CPU (<= 0.05)"
        )


if __name__ == "__main__":
    raise SystemExit(main())
