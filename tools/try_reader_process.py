"""Experiment: process-bag with its bag reading in a process of its own, not a thread.

    .venv/bin/python tools/try_reader_process.py --repeat 30 --runs 5

Not used by pipevision: it answers one question of issue 14. process-bag reads a bag in a
thread beside the pipeline (`pipevision.io.bags.prefetch`); the reader's Python (~0.6-0.8 ms per raw
pair: record headers, 8 messages, pairing, gravity) holds CPython's GIL, and the pipeline waits
for it. Does a reader *process* (which holds no GIL of the pipeline's) bring process-bag to
0.95 of the pipeline-alone rate?

The reader process here runs `BagSource.pending()` as process-bag's thread does, copies each
pair's images into one of a few slots of shared memory and sends the frame's other fields
through a pipe; the main process makes the images views of the slot, runs the pipeline, and
hands the slot back when the pipeline is done with the frame. (A prototype: it forks, it copies
the images once more than the thread does, and it replaces `process_bag.prefetched_pairs` for the
run.) Runs alternate thread, process, and the pipeline alone before each; the table gives every
ratio to the pipeline alone of the same run, whole command and first to last row (steady).
"""

from __future__ import annotations

import argparse
import dataclasses
import multiprocessing as mp
import sys
import tempfile
import time
from collections.abc import Iterator
from multiprocessing import shared_memory
from pathlib import Path
from typing import Any

import numpy as np
from bench_io import _alone_rate, null_processor, sample_frames

from pipevision.io.bags.motion import bag_motion
from pipevision.io.bags.pair_faults import PairFault
from pipevision.io.bags.source import BagSource
from pipevision.io.bags.writer import write_stereo_bag
from pipevision.robot import RobotModel
from pipevision.runs import process_bag as pb
from pipevision.runs.bag_outputs import bag_outputs

_SLOT = 8_000_000  # bytes: a raw 1292x964 pair is 7.5 MB
_SLOTS = 6


def _reader(bag: Path, calib: Path, conn: Any, free: Any, shm_name: str) -> None:
    """The reader process: the pairs of `bag`, their images copied into free slots."""
    shm = shared_memory.SharedMemory(name=shm_name)
    try:
        probe = BagSource(bag)
        src = BagSource(bag, motion=bag_motion(probe.topics, "vehicle", calib), opened=probe)
        for decode in src.pending():
            item = decode()
            if isinstance(item, PairFault):
                conn.send(("fault", item))
                continue
            slot = free.get()
            left, right = item.left, item.right
            dst = np.ndarray(left.size + right.size, np.uint8, shm.buf, slot * _SLOT)
            dst[: left.size] = left.reshape(-1)
            dst[left.size :] = right.reshape(-1)
            del dst
            blank = np.zeros((1, 1, 3), np.uint8)
            meta = dataclasses.replace(item, left=blank, right=blank)
            conn.send(("frame", slot, left.shape, right.shape, meta))
        conn.send(("end", None))
    finally:
        shm.close()


def reader_process_frames(bag: Path, calib: Path) -> Iterator[Any]:
    """The frames of `bag` read by a reader process (module docstring)."""
    ctx = mp.get_context("fork")
    shm = shared_memory.SharedMemory(create=True, size=_SLOT * _SLOTS)
    recv, send = ctx.Pipe(duplex=False)
    free = ctx.Queue()
    for k in range(_SLOTS):
        free.put(k)
    proc = ctx.Process(target=_reader, args=(bag, calib, send, free, shm.name), daemon=True)
    proc.start()
    try:
        while (msg := recv.recv())[0] != "end":
            if msg[0] == "fault":
                yield msg[1]
                continue
            _, slot, shape_l, shape_r, meta = msg
            base = slot * _SLOT
            left = np.ndarray(shape_l, np.uint8, shm.buf, base)
            right = np.ndarray(shape_r, np.uint8, shm.buf, base + left.size)
            frame = dataclasses.replace(meta, left=left, right=right)
            del left, right
            yield frame
            del frame  # the pipeline keeps no image of a frame it is done with
            free.put(slot)
    finally:
        proc.join(timeout=10)
        shm.close()
        shm.unlink()


def main(argv: list[str] | None = None) -> int:
    """Run the comparison and print its table."""
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--n", type=int, default=20, help="pairs rendered")
    p.add_argument("--repeat", type=int, default=30, help="the rendered pairs written R times")
    p.add_argument("--runs", type=int, default=5, help="alternating runs of each reader")
    args = p.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        rendered, rig = sample_frames(args.n, args.repeat, 1.0)
        R = RobotModel.load().T_vehicle_cam[:3, :3]
        bag = write_stereo_bag(root / "raw.bag", rendered, rig, fmt="ros1", R_imu_cam=R)
        del rendered
        cfg = pb.ProcessBagConfig(out_dir=root / "out", resume=False)
        pb.process_bag(bag, null_processor, cfg)  # the calibration folder from camera_info
        calib = bag_outputs(bag, cfg).calib
        probe = BagSource(bag)
        src = BagSource(bag, motion=bag_motion(probe.topics, cfg.imu_frame, calib), opened=probe)
        frames = list(src)
        thread = pb.prefetched_pairs
        readers = {"thread": thread, "process": lambda _: reader_process_frames(bag, calib)}
        ratios: dict[str, list[tuple[float, float]]] = {k: [] for k in readers}
        try:
            for _ in range(args.runs):
                for name, prefetch in readers.items():
                    pb.prefetched_pairs = prefetch
                    alone, *_ = _alone_rate(calib, frames)
                    stamps: list[float] = []
                    t0 = time.perf_counter()
                    pb.process_bag(
                        bag, pb.pipeline_processor, cfg,
                        progress=lambda _, s=stamps: s.append(time.perf_counter()),
                    )  # fmt: skip
                    whole = len(stamps) / (time.perf_counter() - t0)  # (a row per pair)
                    steady = (len(stamps) - 1) / (stamps[-1] - stamps[0])
                    ratios[name].append((whole / alone, steady / alone))
        finally:
            pb.prefetched_pairs = thread
    print(f"process-bag of a raw ROS 1 bag, {len(frames)} pairs, tracking; ratio to alone:")
    print("| reader | whole: median (runs) | steady: median (runs) |")
    print("|---|---|---|")
    for name, rs in ratios.items():
        w, s = (np.array([r[i] for r in rs]) for i in (0, 1))
        print(
            f"| {name} | {np.median(w):.2f} ({', '.join(f'{x:.2f}' for x in w)}) | "
            f"{np.median(s):.2f} ({', '.join(f'{x:.2f}' for x in s)}) |"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
