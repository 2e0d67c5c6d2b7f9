"""Benchmark the tracking mode against per-frame detection on a rendered approach.

    .venv/bin/python tools/bench_tracking.py [--n 40] [--scale 1.0] [--cache FILE]

1. Renders an approach (`pipevision.sim.render.approach`: the camera moves ~1 cm and 0.2 deg per
   frame, 1292x964, the arm stowed in the first half and reaching into view in the second), and the
   same camera path without the pipe for the frames the loss and false-track runs need.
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
"""

from __future__ import annotations

import argparse
import pickle
import tempfile
import time
from pathlib import Path
from typing import Any

import cv2
import numpy as np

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


def render(n: int, scale: float, seed: int, cache: Path | None) -> dict[str, Any]:
    """The approach's frames with and without the pipe (cached in `cache` when given)."""
    if cache is not None and cache.is_file():
        return pickle.loads(cache.read_bytes())
    rig = load_stereo(DEFAULT_CALIB)
    rig = rig if scale == 1.0 else rig.scaled(scale)
    renderer = Renderer(rig, "clear")
    cfg = ApproachConfig(n_frames=n)
    out: dict[str, Any] = {"rig": rig, "period_s": cfg.period_s}
    for key, pipe in (("pipe", True), ("free", False)):
        scenes = approach_scenes(renderer.robot.T_vehicle_cam, seed, cfg, pipe=pipe)
        frames = []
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


def run_modes(
    rig: Any, frames: list[StereoFrame], truths: list[Any], repeats: int = 1
) -> dict[str, list[dict]]:
    """Every mode on the frames, interleaved; per frame: mode, ms, detected, errors.

    With `repeats` > 1 the whole sequence runs that many times (fresh pipelines, the same
    results); a frame's wall and CPU times are the least over the runs (the shared machine's
    load only ever adds time).
    """
    names = list(MODES)
    runs: list[dict[str, list[dict]]] = []
    for _ in range(max(1, repeats)):
        pipes = {
            name: Pipeline(rig, PipelineConfig(line_tracking=tc)) for name, tc in MODES.items()
        }
        rows: dict[str, list[dict]] = {name: [] for name in MODES}
        for i, (f, truth) in enumerate(zip(frames, truths, strict=True)):
            order = names if i % 2 == 0 else names[::-1]
            for name in order:
                c0 = time.thread_time()
                d = pipes[name].process(f)
                cpu_ms = (time.thread_time() - c0) * 1e3
                row = {"mode": d.mode, "ms": d.times_ms["total"], "cpu": cpu_ms}
                row["detected"] = d.detected
                if d.detected and truth is not None:
                    u, p = d.axis.direction, d.axis.point
                    row["angle_deg"] = float(np.degrees(np.arccos(min(1.0, abs(u @ truth[1])))))
                    w = truth[0] - p
                    row["dist_m"] = float(np.linalg.norm(w - (w @ u) * u))
                rows[name].append(row)
        runs.append(rows)
    out = runs[0]
    for name in names:
        for i, row in enumerate(out[name]):
            row["ms"] = min(r[name][i]["ms"] for r in runs)
            row["cpu"] = min(r[name][i]["cpu"] for r in runs)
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
    runs = {
        "approach": run_modes(
            rig, stereo_frames(pipe, period), [it[5] for it in pipe], args.repeats
        ),
        "loss": run_modes(rig, stereo_frames(loss_items, period), [it[5] for it in loss_items]),
        "free": run_modes(rig, stereo_frames(free_items, period), [it[5] for it in free_items]),
    }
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
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
