"""Benchmark the I/O edges: process-bag pairs per second, and the pose stream's latency.

    .venv/bin/python tools/bench_io.py --n 20 --repeat 6 --scale 1.0

1. Sample bags (ROS 1 raw, mcap raw, mcap JPEG) of `n` rendered pairs (`RenderSource`, the arm
   reaching), each written `repeat` times with new stamps: n * repeat pairs per bag, enough that
   the per-command costs (opening the bag, building the pipeline, the pose bag) are weighed
   against a realistic length of bag.
2. process-bag with a null processor (reading, matching, decoding, rows, pose bag: the I/O
   cost alone), then with the pipeline (if `pipevision.vision.pipeline` is there), against the
   pipeline alone on the same frames in memory, and the bound the machine sets on it: each term
   per pair (the pipeline, the command's other work, reading, decoding, the GIL's share, the
   per-bag cost, the cores free; `io_bound`), a table of them per bag kind, the whole command
   against the bound (docs/io.md, "The bound, counted honestly").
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
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
from io_bound import TABLE_HEADER, Marks, Terms, available_cores, nominal_cores, read_decode_cpu

from pipevision.calib_files import load_stereo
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
) -> tuple[float, float, float, float]:
    """Pairs per second of a fresh pipeline (as process-bag builds it) on decoded frames.

    Returns (pairs per wall second, pairs per CPU second of this thread after the first pair
    (which detects without a track), the arm mask's median ms per pair, the first pair's CPU
    seconds).
    """
    process = pipeline_processor(calib, tracking=tracking)
    arm = []
    t, c = time.perf_counter(), time.thread_time()
    for k, f in enumerate(frames):
        arm.append(process.process(f).times_ms.get("arm_mask", 0.0))
        if k == 0:
            c1 = time.thread_time()
    wall = len(frames) / (time.perf_counter() - t)
    cpu = max(1, len(frames) - 1) / (time.thread_time() - (c1 if len(frames) > 1 else c))
    return wall, cpu, float(np.median(arm)), c1 - c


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
    table: list[str] = []
    for fmt, image, name in kinds:
        bag = write_stereo_bag(
            root / name, rendered, rig, fmt=fmt, image=image, R_imu_cam=R_vehicle_cam
        )
        cfg = ProcessBagConfig(out_dir=root / f"out_null_{name}")
        r = process_bag(bag, null_processor, cfg)
        calib = bag_outputs(bag, cfg).calib
        # read and decoded on this thread alone, as process-bag reads them (gravity from the
        # IMU, the size checked); not kept: 7.5 MB a raw pair
        probe = BagSource(bag)
        motion = bag_motion(probe.topics, cfg.imu_frame, calib)
        src = BagSource(bag, motion=motion, image_size=load_stereo(calib).left.size, opened=probe)
        t = time.perf_counter()
        *rdg, _ = read_decode_cpu(src.pending(), src.compressed)
        read = n / (time.perf_counter() - t)
        w, h = load_stereo(calib).left.size
        print(
            f"  {name:12s} {w}x{h}: read+decode {read:7.1f} pairs/s, "
            f"process-bag (null processor) {r.pairs / r.seconds:7.1f} pairs/s"
        )
        if _pipeline_or_none(calib) is None:
            continue
        probe = BagSource(bag)  # the frames as process-bag makes them (gravity from the IMU)
        frames = list(BagSource(bag, motion=motion, opened=probe))
        if name == kinds[0][2]:
            with PosePublisher("tcp://127.0.0.1:*") as pub:
                s = run_stream(ListSource(frames), pipeline_processor(calib), pub)
            print(
                f"  {'':12s} stream with pipeline: frame -> publish latency median "
                f"{s.latency_median_s * 1e3:.1f} ms, p95 {s.latency_p95_s * 1e3:.1f} ms"
            )
        for tracking in modes:
            terms = _bench_pipeline(
                root, name, bag, calib, frames, tracking, repeats, (rdg[0], rdg[1], rdg[2])
            )
            table.append(
                terms.row(f"{name}, {'tracking' if tracking else 'per-frame'}", nominal_cores())
            )
    if table:
        print(f"the bound (tools/io_bound.py), {n} pairs per bag:\n{TABLE_HEADER}")
        print("\n".join(table))


def _bench_pipeline(
    root: Path,
    name: str,
    bag: Path,
    calib: Path,
    frames: list[StereoFrame],
    tracking: bool,
    repeats: int,
    read: tuple[float, float, float],
) -> Terms:
    """process-bag with the pipeline against the pipeline alone on the same frames.

    `read`: (R, D, G) of the bag (`io_bound.read_decode_cpu`). Returns the bound's terms of
    the fastest process-bag run (`io_bound`): P from the pipeline alone, O and F from the run,
    the cores measured before and after it.
    """
    make = functools.partial(pipeline_processor, tracking=tracking)
    make(calib).process(frames[0])  # numba's kernels for these frames: compiled or loaded once
    alone = [_alone_rate(calib, frames, tracking)]
    best: tuple[float, Any, Marks, float, float] | None = None
    for k in range(max(1, repeats)):  # alternating with the pipeline alone; the best run
        if k:
            alone.append(_alone_rate(calib, frames, tracking))
        marks = Marks()
        cores = available_cores()
        t0 = time.perf_counter()
        r = process_bag(
            bag,
            marks.factory(make),
            ProcessBagConfig(out_dir=root / f"out_pipe_{name}", resume=False),
            progress=marks.row,
        )
        t1 = time.perf_counter()
        run = (t1 - t0, r, marks, (cores + available_cores()) / 2, marks.fixed(t0, t1))
        best = run if best is None or run[0] < best[0] else best
    assert best is not None
    whole_s, r, marks, cores, fixed = best
    alone.append(_alone_rate(calib, frames, tracking))  # before and after: the load drifts
    how = "best" if repeats > 1 else "mean"
    pipeline_rate = (
        max(a[0] for a in alone) if repeats > 1 else float(np.mean([a[0] for a in alone]))
    )
    cpu_rate = max(a[1] for a in alone) if repeats > 1 else float(np.mean([a[1] for a in alone]))
    wall, main_cpu, all_cpu, pipe_cpu = marks.steady()  # first to last row, per pair
    steady = 1.0 / wall
    whole = r.pairs / whole_s
    mode = "tracking" if tracking else "per-frame detection (--no-tracking)"
    print(
        f"  {'':12s} {mode}: pipeline alone {pipeline_rate:7.2f} pairs/s ({how} of "
        f"{', '.join(f'{a[0]:.2f}' for a in alone)}), "
        f"process-bag with pipeline {whole:7.2f} pairs/s whole command "
        f"({whole / pipeline_rate:.2f}), {steady:7.2f} pairs/s first to last row "
        f"({steady / pipeline_rate:.2f}) ({r.detected}/{r.pairs} detected); "
        f"arm mask {min(a[2] for a in alone):.2f} ms per pair (median)"
    )
    terms = Terms(
        P=1.0 / cpu_rate,
        O=main_cpu - pipe_cpu,
        R=read[0],
        D=read[1],
        G=read[2],
        F=fixed,  # opening, calibration files, manifest, building the pipeline, pose bag
        warm_up=max(0.0, min(a[3] for a in alone) - 1.0 / cpu_rate),
        c=cores,
        n=r.pairs,
        pipeline_rate=pipeline_rate,
        whole_s=whole_s,
    )
    print(
        f"  {'':12s} per pair: P {terms.P * 1e3:.2f} ms (in process-bag {pipe_cpu * 1e3:.2f}), "
        f"O {terms.O * 1e3:.2f}, R {terms.R * 1e3:.2f}, D {terms.D * 1e3:.2f}, G "
        f"{terms.G * 1e3:.2f}; F {terms.F:.3f} s, warm-up {terms.warm_up:.3f} s; "
        f"{cores:.2f} of {nominal_cores()} cores; "
        f"all threads {all_cpu * 1e3:.2f} ms CPU per pair; bound {terms.bound_rate:.2f} pairs/s "
        f"({terms.bound_rate / pipeline_rate:.2f}), whole command / bound "
        f"{whole / terms.bound_rate:.2f}"
    )
    return terms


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
