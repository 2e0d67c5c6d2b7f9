"""Stereo frames from ROS 1 and ROS 2 (sqlite3, mcap) bags, read with rosbags' AnyReader.

`BagSource(path)` finds the topics (`pipevision.io.bags.topics`; only the two image topics are
required), pairs left and right images by header stamp (`StampMatcher`), decodes Image (any
encoding rosbags-image knows) and CompressedImage to BGR with rosbags-image, and attaches the
arm's joint angles (interpolated) and gravity (from the IMU's linear acceleration, averaged
around the stamp) to each pair (`pipevision.io.bags.signals`). A bag that cannot be read is a
BagFormatError that names the bag, what it lacks and how to fix it, and says how many pairs were
read before it; a fault of one pair skips only that pair (`pipevision.io.bags.pair_faults`).
"""

from __future__ import annotations

import collections
import contextlib
import functools
import math
import threading
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Self, cast

import numpy as np
from rosbags.highlevel import AnyReader

from pipevision.errors import BagFormatError, UsageError
from pipevision.io.bags.motion import BagMotion
from pipevision.io.bags.pair_faults import PairFault, has_stamp_near, nearest_reason
from pipevision.io.bags.reader import (
    camera_info_fields,
    decode_image,
    keep_large_buffers,
    open_reader,
)
from pipevision.io.bags.signals import (
    BagSignals,
    SignalStream,
    gravity_at,
    header_stamp_ns,
    odom_pose,
)
from pipevision.io.bags.stamps import StampMatcher
from pipevision.io.bags.topics import COMPRESSED, BagTopics, describe_topics, discover_topics
from pipevision.io.bags.views import message_views
from pipevision.stereo import StereoRig
from pipevision.vision.frame import StereoFrame
from pipevision.vision.frame_source import FrameTruth

# The arm's joints in a JointState (pipevision.robot.ARM_JOINT_NAMES, without importing pin).
ARM_JOINT_NAMES = tuple(f"arm_joint_{i}" for i in range(1, 8))
# matched pairs held at most while the signals catch up (a slow IMU, a lagging JointState): a
# raw 1292x964 pair is 7.5 MB
_MAX_WAITING = 32


@dataclass(frozen=True)
class BagConfig:
    """How a bag is read."""

    tolerance_s: float = 0.005  # largest |stamp_left - stamp_right| of a pair [s]
    imu_window_s: float = 0.05  # gravity: mean acceleration within +- this of the stamp [s]
    max_gap_s: float = 0.25  # joints / IMU farther than this from the stamp give None [s]
    joint_names: tuple[str, ...] = ARM_JOINT_NAMES  # arm joints, in order, in the JointState
    max_pending: int = 64  # unpaired images kept waiting per side

    def __post_init__(self) -> None:
        for name, flag in (
            ("tolerance_s", "--tolerance-ms"),
            ("imu_window_s", ""),
            ("max_gap_s", ""),
        ):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                via = f" ({flag} / 1000)" if flag else ""
                raise UsageError(
                    f"BagConfig.{name}{via}: expected a finite number >= 0 [s], got {v!r}"
                )
        if not (isinstance(self.max_pending, int) and self.max_pending >= 1):
            raise UsageError(
                f"BagConfig.max_pending: expected an integer >= 1, got {self.max_pending!r}"
            )


class BagSource:
    """A ROS bag as a `FrameSource` of stereo pairs.

    Iterating yields the pairs that can be processed; `pairs()` yields, in bag order, each pair
    either as a `StereoFrame` or as the `PairFault` that skipped it
    (`pipevision.io.bags.pair_faults`).

    Args:
        path: a ROS 1 .bag file or a ROS 2 bag folder.
        config: stamp tolerance, signal windows, joint names.
        motion: the IMU's rotation into `cam` (`R_cam_imu`, None: the IMU is not used for
            gravity) and the camera in the odometry's child frame (`T_child_cam`: each frame's
            `T_world_cam` is the odometry's pose at its stamp times it; None: the odometry is
            not read); `pipevision.io.bags.motion.bag_motion` makes it from a calibration
            (None: neither).
        skip_stamps: left stamps [ns] of pairs to pass over without decoding (resume).
        topics: explicit topic names for `discover_topics` (left, right, left_info, ...).
        image_size: (width, height) [px] the calibration is for; pairs of another size are
            faults (None: not checked).
        opened: a source of the same bag opened before (to read its camera_info): its topics
            and open reader are taken over instead of opening the bag again.

    Attributes:
        topics: the topics read. stats: pairs, unmatched_left/right, skipped, faults (after
        iterating). faults: the `PairFault`s of the last iteration. rig, truths: None (the
        calibration is the caller's; a bag holds no truth).
    """

    def __init__(
        self,
        path: str | Path,
        config: BagConfig | None = None,
        motion: BagMotion | None = None,
        skip_stamps: frozenset[int] | set[int] = frozenset(),
        topics: Mapping[str, str | None] | None = None,
        image_size: tuple[int, int] | None = None,
        opened: BagSource | None = None,
    ) -> None:
        # the reader that found the topics is kept for the first pass over the pairs: opening a
        # bag parses its metadata and builds the deserialisers of its types (~0.1 s)
        self._spare: AnyReader | None = None
        self.path = Path(path)
        self.config = config or BagConfig()
        motion = motion or BagMotion(None, None)
        self.R_cam_imu = None if motion.R_cam_imu is None else np.asarray(motion.R_cam_imu, float)
        self.T_child_cam = motion.T_child_cam
        self.skip_stamps = frozenset(skip_stamps)
        self.image_size = image_size
        self.stats: dict[str, int] = {}
        self.faults: list[PairFault] = []
        self.rig: StereoRig | None = None
        self.truths: Mapping[int, FrameTruth] | None = None
        self._fault_lock = threading.Lock()
        self.is_ros2: bool
        self.types: dict[str, str | None]  # topic -> message type
        self.counts: dict[str, int]  # topic -> message count
        self.topics: BagTopics
        self._infos: dict[str, dict[str, Any]]
        if opened is not None:
            if opened.path != self.path:
                raise UsageError(f"BagSource({self.path}): opened= is another bag, {opened.path}")
            self.is_ros2, self.types, self.counts = opened.is_ros2, opened.types, opened.counts
            self.topics, self._infos = opened.topics, opened._infos
            self._spare, opened._spare = opened._spare, None
            return
        reader = open_reader(self.path)
        try:
            self.is_ros2 = bool(reader.is2)
            info = reader.topics
            self.types = {t: i.msgtype for t, i in info.items()}
            self.counts = {t: i.msgcount for t, i in info.items()}
            self.topics = discover_topics(
                self.types, counts=self.counts, where=str(self.path), **dict(topics or {})
            )
            for topic in (self.topics.left, self.topics.right):
                if not self.counts.get(topic):
                    raise BagFormatError(
                        f"{self.path}: image topic {topic} has no messages; the cameras "
                        f"published nothing while recording. The bag has:\n{self.describe()}"
                    )
            self._infos = self._read_infos(reader)
        except BaseException:
            reader.close()
            raise
        self._spare = reader  # kept open for the first pass: see pending()

    def close(self) -> None:
        """Close the reader kept from the constructor (if no pass over the pairs took it)."""
        spare, self._spare = self._spare, None
        if spare is not None:
            spare.close()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:
        self.close()

    def _reader(self) -> AnyReader:
        """The reader kept from the constructor (once), else a newly opened one."""
        spare, self._spare = self._spare, None
        return spare if spare is not None else open_reader(self.path)

    def __len__(self) -> int:
        return min(self.counts[self.topics.left], self.counts[self.topics.right])

    def describe(self) -> str:
        """The bag's topics, types and message counts."""
        return describe_topics(self.types, self.counts)

    def _messages(self, reader: AnyReader, *topics: str) -> Iterator[tuple[str, int, Any]]:
        """(topic, bag stamp, message) of `topics` in bag order; read errors as BagFormatError."""
        conns = [c for c in reader.connections if c.topic in topics]
        if not conns:  # AnyReader.messages(connections=[]) would yield EVERY message
            return
        try:
            # views of the file where the chunks allow it (no copies), else rosbags' reading
            items = message_views(reader, conns) or reader.messages(connections=conns)
            while (item := next(items, None)) is not None:
                conn, t_bag, raw = item
                # AnyReader.deserialize is annotated bytes; its deserialisers take any buffer
                msg = reader.deserialize(cast(bytes, raw), conn.msgtype)
                yield conn.topic, t_bag, msg
        except Exception as err:  # truncated or corrupt data, whatever layer of rosbags noticed
            raise self._read_error(err, topics) from err

    def _read_infos(self, reader: AnyReader) -> dict[str, dict[str, Any]]:
        infos: dict[str, dict[str, Any]] = {}
        want = {"left": self.topics.left_info, "right": self.topics.right_info}
        for side, topic in want.items():
            for _, _, msg in self._messages(reader, *([topic] if topic else [])):
                infos[side] = camera_info_fields(msg)
                break
        return infos

    @property
    def camera_infos(self) -> dict[str, dict[str, Any]]:
        """{"left": fields, "right": fields} of the first CameraInfo per side (may be empty)."""
        return self._infos

    def __iter__(self) -> Iterator[StereoFrame]:
        """Yield the pairs that can be processed, in bag order (faults are in `faults`)."""
        for item in self.pairs():
            if isinstance(item, StereoFrame):
                yield item

    def pairs(self) -> Iterator[StereoFrame | PairFault]:
        """Yield every matched pair in bag order: its frame, or the fault that skips it.

        `stats` and `faults` are complete when it ends.
        """
        for decode in self.pending():
            yield decode()

    def pending(self) -> Iterator[Callable[[], StereoFrame | PairFault]]:
        """The matched pairs in bag order, read and deserialised but not yet decoded.

        Each item is a callable that checks and decodes its pair into a `StereoFrame` or the
        `PairFault` that skips it (counted in `stats["faults"]` and kept in `faults` when it
        runs); it may run in another thread (`pipevision.io.bags.prefetch` decodes several at once).
        """
        cfg = self.config
        tol = int(round(cfg.tolerance_s * 1e9))
        matcher = StampMatcher(tol, cfg.max_pending)
        self.stats = {"pairs": 0, "unmatched_left": 0, "unmatched_right": 0, "skipped": 0}
        self.stats["faults"] = 0
        self.faults = []
        left, right = self.topics.left, self.topics.right
        # one pass over images and signals; a pair waits until the signals cover its stamp
        stream = SignalStream(
            self.topics, cfg.joint_names, self.R_cam_imu is not None, self.counts, tol,
            int(cfg.imu_window_s * 1e9), with_odom=self.T_child_cam is not None,
        )  # fmt: skip
        waiting: collections.deque[tuple[int, Any, Any, int]] = collections.deque()

        def release(all_: bool) -> Iterator[Callable[[], StereoFrame | PairFault]]:
            while waiting and (all_ or len(waiting) > _MAX_WAITING or stream.covers(waiting[0][0])):
                t_left, msg_l, msg_r, s = waiting.popleft()
                yield functools.partial(self._checked, stream.snapshot(), t_left, msg_l, msg_r, s)

        keep_large_buffers()
        with contextlib.closing(self._reader()) as reader:
            seq = 0
            try:
                for topic, t_bag, msg in self._messages(reader, left, right, *stream.topics):
                    if topic != left and topic != right:
                        stream.add(topic, t_bag, msg)
                        yield from release(False)
                        continue
                    side = 0 if topic == left else 1
                    pair = matcher.push(side, header_stamp_ns(msg, t_bag), msg)
                    if pair is None:
                        continue
                    t_left, msg_l, msg_r = pair
                    seq += 1
                    self.stats["pairs"] = seq
                    if t_left in self.skip_stamps:
                        self.stats["skipped"] += 1
                        continue
                    waiting.append((t_left, msg_l, msg_r, seq - 1))
                    yield from release(False)
            except BagFormatError:
                yield from release(True)  # the pairs read before the bag's fault
                raise
            yield from release(True)  # the bag ended: every signal is complete
            matcher.finish()
            self.stats["unmatched_left"], self.stats["unmatched_right"] = matcher.unmatched

    def _checked(
        self, sig: BagSignals, t_left: int, msg_l: Any, msg_r: Any, seq: int
    ) -> StereoFrame | PairFault:
        """`_pair`, with a fault counted and kept (callers may be on several threads)."""
        item = self._pair(sig, t_left, msg_l, msg_r, seq)
        if isinstance(item, PairFault):
            with self._fault_lock:
                self.stats["faults"] += 1
                self.faults.append(item)
        return item

    def _pair(
        self, sig: BagSignals, t_left: int, msg_l: Any, msg_r: Any, seq: int
    ) -> StereoFrame | PairFault:
        """The frame of a matched pair, or the first fault found in it."""
        cfg, tops = self.config, self.topics
        tol, gap = int(round(cfg.tolerance_s * 1e9)), int(cfg.max_gap_s * 1e9)
        t_right = header_stamp_ns(msg_r, t_left)

        def fault(topic: str, t: int, kind: str, problem: str) -> PairFault:
            reason = f"{topic} at {t} ns: {problem}; the pair at {t_left} ns is skipped"
            return PairFault(t_left, seq, topic, t, kind, reason, str(self.path))

        sides = (
            ("left", tops.left, tops.left_info, t_left),
            ("right", tops.right, tops.right_info, t_right),
        )
        for side, image_topic, info, t in sides:
            # Only a camera_info published with every image can be missing for one; it is
            # matched within half its period (drivers that leave its stamp 0 get the bag's).
            stamps = sig.info_stamps.get(side)
            per_image = stamps is not None and 2 * stamps.size > self.counts[image_topic]
            near = max(tol, sig.info_half_period_ns.get(side, 0))
            if info and stamps is not None and per_image and not has_stamp_near(stamps, t, near):
                problem = (
                    f"no message within {near / 1e6:g} ms of the {image_topic} image (the topic "
                    "has one per image elsewhere: the recording dropped it)"
                )
                return fault(info, t, "camera_info", problem)
        images = []
        for (_, topic, _, t), msg in zip(sides, (msg_l, msg_r), strict=True):
            try:
                images.append(decode_image(msg, f"{topic} at {t} ns"))
            except BagFormatError as err:
                return fault(topic, t, "image", str(err).split(": ", 1)[1])
        sizes = [(int(img.shape[1]), int(img.shape[0])) for img in images]
        if sizes[1] != sizes[0]:
            return fault(
                tops.right,
                t_right,
                "image_size",
                f"image is {_wh(sizes[1])} but the left is {_wh(sizes[0])}",
            )
        if self.image_size is not None and sizes[0] != tuple(self.image_size):
            problem = f"image is {_wh(sizes[0])}, the calibration is for {_wh(self.image_size)}"
            return fault(tops.left, t_left, "image_size", problem + " (pass the matching --calib)")
        q_arm = None if sig.joints is None else sig.joints.interpolate(t_left, gap)
        if q_arm is not None and not np.all(np.isfinite(q_arm)) and tops.joints:
            t_bad, why = nearest_reason(sig.bad.get(tops.joints), t_left)
            return fault(tops.joints, t_bad, "joints", why)
        half = int(cfg.imu_window_s * 1e9)
        gravity = gravity_at(sig.acc, self.R_cam_imu, t_left, half, gap)
        if gravity is not None and not np.all(np.isfinite(gravity)) and tops.imu:
            t_bad, why = nearest_reason(sig.bad.get(tops.imu), t_left)
            return fault(tops.imu, t_bad, "imu", why)
        T_world_cam = None
        if self.T_child_cam is not None:
            T_odom_child = odom_pose(sig.odom, t_left, gap)
            T_world_cam = None if T_odom_child is None else T_odom_child @ self.T_child_cam
        return StereoFrame(
            left=images[0],
            right=images[1],
            stamp_ns=t_left,
            q_arm=q_arm,
            gravity_cam=gravity,
            seq=seq,
            source=str(self.path),
            frame_id=str(msg_l.header.frame_id) or "cam",
            T_world_cam=T_world_cam,
        )

    def _read_error(self, err: Exception, topics: tuple[str, ...]) -> BagFormatError:
        n = self.stats.get("pairs", 0)
        return BagFormatError(
            f"{self.path}: reading {', '.join(topics)} failed after {n} stereo pairs: the bag's "
            f"data is truncated or corrupt ({type(err).__name__}: {err}); the rows written so "
            "far are kept. Repair the bag (`rosbag reindex` for ROS 1, `mcap recover` for mcap, "
            "`ros2 bag reindex` for ROS 2) and run again to resume"
        )

    @property
    def compressed(self) -> bool:
        """True when the images are CompressedImage."""
        return self.types[self.topics.left] == COMPRESSED


def _wh(size: tuple[int, int]) -> str:
    return f"{size[0]}x{size[1]}"
