"""Benchmark the I/O edges: process-bag pairs per second, and the pose stream's latency.

    .venv/bin/python tools/bench_io.py --n 20 --repeat 6 --scale 1.0

1. Sample bags (ROS 1 raw, mcap raw, mcap JPEG) of `n` rendered pairs (`RenderSource`, the arm
   reaching), each written `repeat` times with new stamps: n * repeat pairs per bag, enough that
   the per-command costs (opening the bag, building the pipeline, the pose bag) are weighed
   against a realistic length of bag.
2. process-bag with a null processor (reading, matching, decoding, rows, pose bag: the I/O
   cost alone), then with the pipeline (if `pipevision.vision.pipeline` is there), against the
   pipeline alone on the same frames in memory.
3. The stream: publish -> receive latency over tcp://127.0.0.1 (transport), and frame arrival ->
   publish with the pipeline (what a controller waits for).
4. The arm moving (`--arm moving` or `both`, the default): the pairs rendered with every joint
   turning 0.003 rad per frame (as in every grasp and real bag: the arm mask is recomputed
   every frame), a ROS 1 raw bag of them through the same runs; every pipeline line prints
   the arm mask's median ms per pair.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import os
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from pipevision.io.bags.motion import bag_motion
from pipevision.io.bags.source import BagSource
from pipevision.io.bags.writer import write_stereo_bag
from pipevision.io.sources import ListSource
from pipevision.io.stream.poses import PosePublisher, PoseSubscriber
from pipevision.robot import RobotModel
from pipevision.runs.bag_outputs import bag_outputs
from pipevision.runs.process_bag import ProcessBagConfig, process_bag
from pipevision.runs.processor_factory import pipeline_processor
from pipevision.runs.stream_run import run_stream
from pipevision.sim.render.render_source import RenderSource
from pipevision.vision.detection import Detection
from pipevision.vision.frame import StereoFrame


@dataclasses.dataclass(frozen=True)
class _NullDetection(Detection):
    """Nothing found, nothing run: its JSON is a fixed miss."""

    def to_json(self) -> dict[str, Any]:
        return {"detected": False, "T_cam_pipe": None, "diagnostics": {"failed_stage": "none"}}


class _NullProcessor:
    cfg = None

    def process(self, frame: StereoFrame) -> Detection:
        none: Any = None  # the stages' results: none ran
        return _NullDetection(frame.stamp_ns, frame.seq, none, *(None,) * 7, {}, 0.0)


def null_processor(calib_dir: Path) -> _NullProcessor:
    """A processor that does nothing: what remains is the I/O."""
    return _NullProcessor()


def _pipeline_or_none(calib: Path) -> Any:
    try:
        return pipeline_processor(calib)
    except Exception as err:  # no pipeline yet, or it cannot run here
        print(f"  (pipeline not available: {err})")
        return None


ARM_STEP_RAD = 0.003  # the moving arm: every joint turns by this per frame


def sample_frames(
    n: int, repeat: int, scale: float, arm_step_rad: float = 0.0
) -> tuple[list[StereoFrame], Any]:
    """The `n` rendered pairs repeated `repeat` times, stamped every 0.1 s, and the rig.

    `arm_step_rad`: every joint turns by this per rendered frame (back at each repeat).
    """
    src = RenderSource(
        n=n, seed=0, scale=scale, condition="clear", arm="reach", arm_step_rad=arm_step_rad
    )
    one = list(src)
    frames = []
    for r in range(repeat):
        for i, f in enumerate(one):
            k = r * len(one) + i
            frames.append(dataclasses.replace(f, stamp_ns=(k + 1) * 100_000_000, seq=k))
    return frames, src.rig


def _alone_rate(
    calib: Path, frames: list[StereoFrame], tracking: bool = True
) -> tuple[float, float, float]:
    """Pairs per second of a fresh pipeline (as process-bag builds it) on decoded frames.

    Returns (pairs per wall second, pairs per CPU second of this thread, the arm mask's
    median ms per pair).
    """
    process = pipeline_processor(calib, tracking=tracking)
    arm = []
    t, c = time.perf_counter(), time.thread_time()
    for f in frames:
        arm.append(process.process(f).times_ms.get("arm_mask", 0.0))
    wall, cpu = len(frames) / (time.perf_counter() - t), len(frames) / (time.thread_time() - c)
    return wall, cpu, float(np.median(arm))


def bench_bags(
    root: Path,
    n: int,
    scale: float,
    repeat: int = 1,
    repeats: int = 1,
    modes: tuple[bool, ...] = (True,),
    arm: str = "still",
) -> None:
    """Pairs per second of process-bag, with and without the pipeline (tracking on/off).

    `arm` "moving": the pairs rendered with the arm moving, the ROS 1 raw bag only.
    """
    kinds: tuple[tuple[str, str, str], ...] = (
        ("ros1", "raw", "ros1_raw.bag"),
        ("mcap", "raw", "mcap_raw"),
        ("mcap", "compressed", "mcap_jpeg"),
    )
    step = ARM_STEP_RAD if arm == "moving" else 0.0
    if arm == "moving":
        kinds = (("ros1", "raw", "ros1_raw_arm_moving.bag"),)
    rendered, rig = sample_frames(n, repeat, scale, step)
    n = len(rendered)
    print(
        f"process-bag, {n} pairs per bag ({n // repeat} rendered x {repeat}), scale {scale}, "
        f"arm {arm}" + (f" ({step} rad per joint per frame):" if step else ":")
    )
    R_vehicle_cam = RobotModel.load().T_vehicle_cam[:3, :3]
    for fmt, image, name in kinds:
        bag = write_stereo_bag(
            root / name, rendered, rig, fmt=fmt, image=image, R_imu_cam=R_vehicle_cam
        )
        opened = BagSource(bag)  # (the open's fixed cost is counted in process-bag's per bag)
        t, c = time.perf_counter(), time.thread_time()
        size = None
        for f in opened:  # read and decoded on this thread alone (not kept: 7.5 MB a raw pair)
            size = size or f.size
        read, read_cpu_s = n / (time.perf_counter() - t), (time.thread_time() - c) / n
        cfg = ProcessBagConfig(out_dir=root / f"out_null_{name}")
        r = process_bag(bag, null_processor, cfg)
        assert size is not None
        w, h = size
        print(
            f"  {name:12s} {w}x{h}: read+decode {read:7.1f} pairs/s, "
            f"process-bag (null processor) {r.pairs / r.seconds:7.1f} pairs/s"
        )
        calib = bag_outputs(bag, cfg).calib
        if _pipeline_or_none(calib) is None:
            continue
        probe = BagSource(bag)  # the frames as process-bag makes them (gravity from the IMU)
        src = BagSource(bag, motion=bag_motion(probe.topics, cfg.imu_frame, calib), opened=probe)
        frames = list(src)
        if name == kinds[0][2]:
            with PosePublisher("tcp://127.0.0.1:*") as pub:
                s = run_stream(ListSource(frames), pipeline_processor(calib), pub)
            print(
                f"  {'':12s} stream with pipeline: frame -> publish latency median "
                f"{s.latency_median_s * 1e3:.1f} ms, p95 {s.latency_p95_s * 1e3:.1f} ms"
            )
        for tracking in modes:
            _bench_pipeline(root, name, bag, calib, frames, tracking, repeats, read_cpu_s)


def _bench_pipeline(
    root: Path,
    name: str,
    bag: Path,
    calib: Path,
    frames: list[StereoFrame],
    tracking: bool,
    repeats: int,
    read_cpu_s: float,
) -> None:
    """process-bag with the pipeline against the pipeline alone on the same frames.

    Also prints the bound the machine sets: with `read_cpu_s` of reading and decoding per pair
    beside the pipeline's CPU, c cores give at most pipeline / max(pipeline, (pipeline +
    reading) / c) of the pipeline's rate (the GIL aside).
    """
    make = functools.partial(pipeline_processor, tracking=tracking)
    alone = [_alone_rate(calib, frames, tracking)]
    best: tuple[float, Any, list[float], float, float] | None = None
    for k in range(max(1, repeats)):  # alternating with the pipeline alone; the best run
        if k:
            alone.append(_alone_rate(calib, frames, tracking))
        stamps: list[float] = []
        c0, p0, t0 = time.thread_time(), time.process_time(), time.perf_counter()
        r = process_bag(
            bag,
            make,
            ProcessBagConfig(out_dir=root / f"out_pipe_{name}", resume=False),
            progress=lambda _, s=stamps: s.append(time.perf_counter()),
        )
        run = (time.perf_counter() - t0, r, stamps, time.thread_time() - c0,
               time.process_time() - p0)  # fmt: skip
        best = run if best is None or run[0] < best[0] else best
    assert best is not None
    _, r, stamps, main_cpu, all_cpu = best
    alone.append(_alone_rate(calib, frames, tracking))  # before and after: the load drifts
    how = "best" if repeats > 1 else "mean"
    pipeline_rate = (
        max(a[0] for a in alone) if repeats > 1 else float(np.mean([a[0] for a in alone]))
    )
    cpu_rate = max(a[1] for a in alone) if repeats > 1 else float(np.mean([a[1] for a in alone]))
    # steady state: from the first row to the last (the bag opened, the pipeline built)
    steady = (len(stamps) - 1) / (stamps[-1] - stamps[0]) if len(stamps) > 1 else float("nan")
    whole = r.pairs / r.seconds
    fixed = r.seconds - r.pairs / steady  # opening, calibration files, manifest, pose bag
    mode = "tracking" if tracking else "per-frame detection (--no-tracking)"
    print(
        f"  {'':12s} {mode}: pipeline alone {pipeline_rate:7.2f} pairs/s ({how} of "
        f"{', '.join(f'{a[0]:.2f}' for a in alone)}), "
        f"process-bag with pipeline {whole:7.2f} pairs/s whole command "
        f"({whole / pipeline_rate:.2f}), {steady:7.2f} pairs/s first to last row "
        f"({steady / pipeline_rate:.2f}) ({r.detected}/{r.pairs} detected); per-bag cost "
        f"{fixed:.3f} s; arm mask {min(a[2] for a in alone):.2f} ms per pair (median)"
    )
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    pipe_s = 1.0 / cpu_rate
    bound = pipe_s / max(pipe_s, (pipe_s + read_cpu_s) / max(1, cores or 1))
    print(
        f"  {'':12s} reading+decoding {read_cpu_s * 1e3:.2f} ms CPU per pair beside the "
        f"pipeline's {pipe_s * 1e3:.2f}: at most {bound:.2f} on {cores} cores"
    )
    print(
        f"  {'':12s} CPU: pipeline alone {cpu_rate:7.2f} pairs per CPU s; process-bag's "
        f"main thread {r.pairs / main_cpu:7.2f} ({r.pairs / main_cpu / cpu_rate:.2f}), all "
        f"its threads {r.pairs / all_cpu:7.2f} ({r.pairs / all_cpu / cpu_rate:.2f})"
    )


def bench_stream(n: int) -> None:
    """Median publish -> receive latency over local TCP."""
    with (
        PosePublisher("tcp://127.0.0.1:*", heartbeat_s=0.05) as pub,
        PoseSubscriber(pub.endpoint) as sub,
    ):
        assert sub.wait_ready(5.0), "no heartbeat from the publisher"
        lat: list[float] = []

        def receive() -> None:
            for _ in range(n):
                m = sub.recv(timeout_s=5.0)
                if m is None:
                    return
                lat.append(time.time_ns() - m.data["publish_ns"])

        th = threading.Thread(target=receive)
        th.start()
        T = np.eye(4)
        T[2, 3] = 1.5
        for i in range(n):
            pub.publish({"detected": True, "T_cam_pipe": T}, i, i)
            time.sleep(0.002)  # a 500 Hz stream, far above the camera's rate
        th.join(10)
    a = np.asarray(lat) * 1e-6
    print(
        f"stream: {len(a)}/{n} poses received, publish -> receive latency median "
        f"{np.median(a):.3f} ms, p95 {np.percentile(a, 95):.3f} ms"
    )


def main(argv: list[str] | None = None) -> int:
    """Run the benchmarks."""
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--n", type=int, default=20, help="pairs rendered per bag")
    p.add_argument("--repeat", type=int, default=1, help="the rendered pairs written R times")
    p.add_argument(
        "--repeats",
        type=int,
        default=1,
        help="process-bag runs alternating with the pipeline alone; the best of each counts",
    )
    p.add_argument("--scale", type=float, default=1.0, help="image scale of calib/sim")
    p.add_argument("--messages", type=int, default=2000, help="poses for the stream latency")
    p.add_argument(
        "--arm",
        choices=("still", "moving", "both"),
        default="both",
        help="the arm still, moving (0.003 rad per joint per frame; ROS 1 raw bag), or both",
    )
    p.add_argument(
        "--tracking",
        choices=("on", "off", "both"),
        default="on",
        help="the pipeline's mode (process-bag's default: on; off = --no-tracking)",
    )
    args = p.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        modes = {"on": (True,), "off": (False,), "both": (True, False)}[args.tracking]
        arms = ("still", "moving") if args.arm == "both" else (args.arm,)
        for arm in arms:
            bench_bags(Path(tmp), args.n, args.scale, args.repeat, args.repeats, modes, arm)
    bench_stream(args.messages)
    return 0


if __name__ == "__main__":
    sys.exit(main())
