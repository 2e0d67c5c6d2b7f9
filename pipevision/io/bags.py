"""Stereo frames from ROS 1 and ROS 2 (sqlite3, mcap) bags, read with rosbags' AnyReader.

`BagSource(path)` finds the topics (`pipevision.io.topics`), pairs left and right images by
header stamp (`StampMatcher`), decodes Image (any encoding rosbags-image knows) and
CompressedImage to BGR with rosbags-image, and attaches the arm's joint angles (interpolated)
and gravity (from the IMU's linear acceleration, averaged around the stamp) to each pair.
Every failure of the bag itself is a BagFormatError that says what was read before it.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.highlevel import AnyReader
from rosbags.image import ImageError as RosImageError
from rosbags.image import message_to_cvimage

from pipevision.errors import BagFormatError
from pipevision.io.stamps import SampledSignal, StampMatcher
from pipevision.io.topics import COMPRESSED, BagTopics, describe_topics, discover_topics
from pipevision.vision.frame import StereoFrame

# The arm's joints in a JointState (pipevision.robot.ARM_JOINT_NAMES, without importing pin).
ARM_JOINT_NAMES = tuple(f"arm_joint_{i}" for i in range(1, 8))
# IMU axes -> `cam` for the IMU frames `imu_rotation` knows (vehicle: SNAME x fwd, y stbd, z down;
# vehicle_flu: ROS REP 103 base_link x fwd, y left, z up).
IMU_FRAMES = ("cam", "vehicle", "vehicle_flu")


@dataclass(frozen=True)
class BagConfig:
    """How a bag is read."""

    tolerance_s: float = 0.005  # largest |stamp_left - stamp_right| of a pair [s]
    imu_window_s: float = 0.05  # gravity: mean acceleration within +- this of the stamp [s]
    max_gap_s: float = 0.25  # joints / IMU farther than this from the stamp give None [s]
    joint_names: tuple[str, ...] = ARM_JOINT_NAMES  # arm joints, in order, in the JointState
    max_pending: int = 64  # unpaired images kept waiting per side


def imu_rotation(imu_frame: str, T_vehicle_cam: np.ndarray | None = None) -> np.ndarray:
    """R_cam_imu (3, 3) for an IMU whose axes are those of `imu_frame` (one of IMU_FRAMES)."""
    if imu_frame == "cam":
        return np.eye(3)
    if imu_frame not in IMU_FRAMES:
        raise BagFormatError(f"imu frame {imu_frame!r}: expected one of {IMU_FRAMES}")
    if T_vehicle_cam is None:
        raise BagFormatError(f"imu frame {imu_frame!r} needs T_vehicle_cam (system extrinsics)")
    R_cam_vehicle = np.asarray(T_vehicle_cam, float)[:3, :3].T
    return R_cam_vehicle @ (np.diag([1.0, -1.0, -1.0]) if imu_frame == "vehicle_flu" else np.eye(3))


def stamp_ns(header: Any) -> int:
    """A ROS header's stamp in integer nanoseconds."""
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def decode_image(msg: Any, where: str) -> np.ndarray:
    """A sensor_msgs Image or CompressedImage as (H, W, 3) uint8 BGR, via rosbags-image."""
    try:
        if not hasattr(msg, "format"):
            msg = _unpadded(msg)
        img = message_to_cvimage(msg, "bgr8")
    except (RosImageError, AssertionError, ValueError, TypeError) as err:
        enc = getattr(msg, "format", None) or getattr(msg, "encoding", "?")
        raise BagFormatError(
            f"{where}: cannot decode image with encoding/format {enc!r} ({err or 'no data'}); "
            "expected an 8/16-bit mono, colour or Bayer Image or a JPEG/PNG CompressedImage"
        ) from err
    img = np.asarray(img)
    if img.ndim == 2:  # a grey JPEG/PNG decodes to one channel: repeat it
        img = np.repeat(img[:, :, None], 3, axis=2)
    if img.dtype != np.uint8:  # a 16-bit PNG: keep the top byte
        img = (img // 257).astype(np.uint8) if img.dtype == np.uint16 else img.astype(np.uint8)
    return np.ascontiguousarray(img[:, :, :3])


def _unpadded(msg: Any) -> Any:
    """The Image with row padding (step > width * pixel size) removed; rosbags-image needs it."""
    height, step = int(msg.height), int(msg.step)
    width_bytes = _pixel_bytes(msg.encoding) * int(msg.width)
    if len(msg.data) < height * max(step, width_bytes) or step < width_bytes:
        raise ValueError(
            f"{len(msg.data)} data bytes for {height} rows of {width_bytes} bytes (step {step})"
        )
    if step == width_bytes:
        return msg
    rows = np.asarray(msg.data)[: height * step].reshape(height, step)[:, :width_bytes]
    return dataclasses.replace(msg, data=np.ascontiguousarray(rows).reshape(-1))


def _pixel_bytes(encoding: str) -> int:
    from rosbags.image.image import to_cvtype

    depth, _, _, nchan = to_cvtype(encoding)
    return depth // 8 * nchan


def _decoded(left: tuple[Any, str], right: tuple[Any, str], **fields: Any) -> StereoFrame:
    """The StereoFrame of a pair of image messages (each with its place for errors)."""
    return StereoFrame(left=decode_image(*left), right=decode_image(*right), **fields)


@contextmanager
def open_bag(path: str | Path) -> Iterator[AnyReader]:
    """An open AnyReader on a ROS 1 .bag file or a ROS 2 bag folder; errors as BagFormatError."""
    path = Path(path)
    if not path.exists():
        raise BagFormatError(f"{path}: bag not found")
    try:
        reader = AnyReader([path])
        reader.open()
    except Exception as err:  # rosbags raises several types (reader, storage, sqlite, mcap)
        raise BagFormatError(
            f"{path}: cannot open the bag ({type(err).__name__}: {err}); expected a ROS 1 .bag "
            "or a ROS 2 bag folder (metadata.yaml + .db3/.mcap). A truncated bag (recording cut "
            "short) must be repaired first: `rosbag reindex` (ROS 1), `mcap recover` (mcap), "
            "`ros2 bag reindex` (ROS 2)"
        ) from err
    try:
        yield reader
    finally:
        reader.close()


def camera_info_fields(msg: Any) -> dict[str, Any]:
    """K (3, 3), D (n,), R (3, 3), P (3, 4), size and model of a CameraInfo (ROS 1 or ROS 2)."""

    def get(name: str) -> np.ndarray:
        return np.asarray(getattr(msg, name if hasattr(msg, name) else name.lower()), float)

    return {
        "width": int(msg.width),
        "height": int(msg.height),
        "distortion_model": str(msg.distortion_model or "plumb_bob"),
        "K": get("K").reshape(3, 3),
        "D": get("D").reshape(-1),
        "R": get("R").reshape(3, 3),
        "P": get("P").reshape(3, 4),
        "frame_id": str(msg.header.frame_id),
    }


class BagSource:
    """A ROS bag as a `FrameSource` of stereo pairs.

    Args:
        path: a ROS 1 .bag file or a ROS 2 bag folder.
        config: stamp tolerance, signal windows, joint names.
        R_cam_imu: (3, 3) rotation of the IMU axes into `cam` (see `imu_rotation`); None: the
            IMU is not used for gravity.
        skip_stamps: left stamps [ns] of pairs to pass over without decoding (resume).
        topics: explicit topic names for `discover_topics` (left, right, left_info, ...).

    Attributes:
        topics: the topics read. stats: pairs, unmatched_left/right, skipped (after iterating).
    """

    def __init__(
        self,
        path: str | Path,
        config: BagConfig | None = None,
        R_cam_imu: np.ndarray | None = None,
        skip_stamps: frozenset[int] | set[int] = frozenset(),
        topics: Mapping[str, str | None] | None = None,
    ) -> None:
        self.path = Path(path)
        self.config = config or BagConfig()
        self.R_cam_imu = None if R_cam_imu is None else np.asarray(R_cam_imu, float)
        self.skip_stamps = frozenset(skip_stamps)
        self.stats: dict[str, int] = {}
        with open_bag(self.path) as reader:
            self.is_ros2 = bool(reader.is2)
            info = reader.topics
            self.types = {t: i.msgtype for t, i in info.items()}
            self.counts = {t: i.msgcount for t, i in info.items()}
            self.topics: BagTopics = discover_topics(
                self.types, counts=self.counts, where=str(self.path), **dict(topics or {})
            )
            self._infos = self._read_infos(reader)

    def __len__(self) -> int:
        return min(self.counts[self.topics.left], self.counts[self.topics.right])

    def describe(self) -> str:
        """The bag's topics, types and message counts."""
        return describe_topics(self.types, self.counts)

    def _connections(self, reader: AnyReader, *names: str | None) -> list[Any]:
        return [c for c in reader.connections if c.topic in names]

    def _read_infos(self, reader: AnyReader) -> dict[str, dict[str, Any]]:
        infos: dict[str, dict[str, Any]] = {}
        want = {"left": self.topics.left_info, "right": self.topics.right_info}
        for side, topic in want.items():
            if topic is None:
                continue
            for conn, _, raw in reader.messages(connections=self._connections(reader, topic)):
                infos[side] = camera_info_fields(reader.deserialize(raw, conn.msgtype))
                break
        return infos

    @property
    def camera_infos(self) -> dict[str, dict[str, Any]]:
        """{"left": fields, "right": fields} of the first CameraInfo per side (may be empty)."""
        return self._infos

    def _signals(self, reader: AnyReader) -> tuple[SampledSignal | None, SampledSignal | None]:
        joints: tuple[list[int], list[np.ndarray]] = ([], [])
        acc: tuple[list[int], list[list[float]]] = ([], [])
        names = self.config.joint_names
        conns = self._connections(reader, self.topics.joints, self.topics.imu)
        for conn, t_bag, raw in reader.messages(connections=conns):
            msg: Any = reader.deserialize(raw, conn.msgtype)
            t = stamp_ns(msg.header) or t_bag
            if conn.topic == self.topics.joints:
                pos = np.asarray(msg.position, float)
                index = {n: i for i, n in enumerate(msg.name)}
                if all(n in index for n in names):
                    joints[0].append(t)
                    joints[1].append(pos[[index[n] for n in names]])
                elif not msg.name and pos.size == len(names):
                    joints[0].append(t)
                    joints[1].append(pos)
            else:
                a = msg.linear_acceleration
                acc[0].append(t)
                acc[1].append([a.x, a.y, a.z])
        sj = SampledSignal(*joints) if joints[0] else None
        sa = SampledSignal(*acc) if acc[0] and self.R_cam_imu is not None else None
        return sj, sa

    def _gravity(self, acc: SampledSignal | None, t: int) -> np.ndarray | None:
        if acc is None or self.R_cam_imu is None:
            return None
        half = int(self.config.imu_window_s * 1e9)
        a = acc.mean_around(t, half)
        if a is None:
            a = acc.interpolate(t, int(self.config.max_gap_s * 1e9))
        n = None if a is None else float(np.linalg.norm(a))
        if a is None or not n:
            return None
        # An accelerometer at rest measures the reaction to gravity: gravity points along -a.
        return self.R_cam_imu @ (-a / n)

    def __iter__(self) -> Iterator[StereoFrame]:
        """Yield the matched pairs in bag order; stats are complete when it ends."""
        for decode in self.pending():
            yield decode()

    def pending(self) -> Iterator[Callable[[], StereoFrame]]:
        """The matched pairs in bag order, read and deserialised but not yet decoded.

        Each item is a callable that decodes its pair into a `StereoFrame`; it may run in
        another thread (`pipevision.io.prefetch` decodes several at once).
        """
        cfg = self.config
        matcher = StampMatcher(int(round(cfg.tolerance_s * 1e9)), cfg.max_pending)
        self.stats = {"pairs": 0, "unmatched_left": 0, "unmatched_right": 0, "skipped": 0}
        gap = int(cfg.max_gap_s * 1e9)
        left, right = self.topics.left, self.topics.right
        with open_bag(self.path) as reader:
            try:
                joints, acc = self._signals(reader)
                messages = reader.messages(connections=self._connections(reader, left, right))
            except Exception as err:
                raise self._read_error(err, 0) from err
            seq = 0
            while True:
                try:
                    item = next(messages, None)
                    if item is None:
                        break
                    conn, t_bag, raw = item
                    msg: Any = reader.deserialize(raw, conn.msgtype)
                except Exception as err:  # truncated or corrupt data, whatever layer noticed
                    raise self._read_error(err, seq) from err
                t = stamp_ns(msg.header) or t_bag
                pair = matcher.push(0 if conn.topic == left else 1, t, msg)
                if pair is None:
                    continue
                t_left, msg_l, msg_r = pair
                seq += 1
                self.stats["pairs"] = seq
                if t_left in self.skip_stamps:
                    self.stats["skipped"] += 1
                    continue
                yield functools.partial(
                    _decoded,
                    (msg_l, f"{self.path}: {left} at {t_left} ns"),
                    (msg_r, f"{self.path}: {right} at {t_left} ns"),
                    stamp_ns=t_left,
                    q_arm=None if joints is None else joints.interpolate(t_left, gap),
                    gravity_cam=self._gravity(acc, t_left),
                    seq=seq - 1,
                    source=str(self.path),
                    frame_id=str(msg_l.header.frame_id) or "cam",
                )
            matcher.finish()
            self.stats["unmatched_left"], self.stats["unmatched_right"] = matcher.unmatched

    def _read_error(self, err: Exception, n_pairs: int) -> BagFormatError:
        return BagFormatError(
            f"{self.path}: the bag is truncated or corrupt after {n_pairs} stereo pairs "
            f"({type(err).__name__}: {err}); the rows written so far are kept"
        )

    @property
    def compressed(self) -> bool:
        """True when the images are CompressedImage."""
        return self.types[self.topics.left] == COMPRESSED
