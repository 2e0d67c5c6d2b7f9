"""Writing bags: stereo test bags of frames, and the output bag of pipe poses.

`write_stereo_bag` writes what a ROS stereo driver records (left/right Image or CompressedImage,
camera_info, /joint_states, /imu/data) as ROS 1, ROS 2 sqlite3 or ROS 2 mcap; it exists for
tests and examples (`pipevision.sim.render.render_source.make_sample_bag`,
`tools/make_sample_bag.py`).
`write_pose_bag` writes one geometry_msgs/PoseStamped per pair with a pose, and a
diagnostic_msgs/DiagnosticStatus per pair (the detection status, with the row's calib_sha256),
and the run's provenance record once on /pipevision/provenance, in the same ROS version as the
input bag.
"""

from __future__ import annotations

import functools
import json
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Writer2
from rosbags.typesys import Stores, get_typestore

from pipevision.errors import BagFormatError
from pipevision.io.bags.source import ARM_JOINT_NAMES
from pipevision.stereo import StereoRig
from pipevision.transforms import quat_xyzw
from pipevision.vision.frame import StereoFrame

BAG_FORMATS = ("ros1", "sqlite3", "mcap")
ENCODINGS = ("bgr8", "rgb8", "mono8", "bgra8", "rgba8", "mono16", "bgr16", "bayer_rggb8")
POSE_TOPIC = "/pipevision/pipe_pose"
STATUS_TOPIC = "/pipevision/status"
PROVENANCE_TOPIC = "/pipevision/provenance"  # std_msgs/String: the manifest record, as JSON
GRAVITY_MPS2 = 9.80665


@functools.cache
def _typestore(store: Stores) -> Any:
    """The typestore of `store`, one per process.

    rosbags compiles a serialiser per message type on a typestore's first use of it: ~20 ms per
    output bag with a fresh typestore each.
    """
    return get_typestore(store)


_STORAGE_SUFFIX = {"mcap": ".mcap", "sqlite3": ".db3"}


def bag_target(path: str | Path, fmt: str) -> Path:
    """Where a bag of `fmt` asked for at `path` goes: a `.bag` file, or a ROS 2 bag folder.

    ROS 2 bags are folders (`NAME/NAME.mcap` + metadata.yaml): a path that names the storage
    file (`out/sample.mcap`, `.db3`) means the folder `out/sample`, not `out/sample.mcap/
    sample.mcap.mcap`. A ROS 1 bag gets `.bag` when it has no suffix. The parent folder is
    created.

    Raises:
        BagFormatError: the suffix is another format's (`x.mcap` with fmt "ros1"), or the bag
            exists already.
    """
    p = Path(path)
    if fmt not in BAG_FORMATS:
        raise BagFormatError(f"bag format {fmt!r}: expected one of {BAG_FORMATS}")
    other = {".bag": "ros1", **{s: f for f, s in _STORAGE_SUFFIX.items()}}
    if p.suffix in other and other[p.suffix] != fmt:
        raise BagFormatError(
            f"{p}: a {p.suffix} name for a {fmt} bag; give the format that matches the name "
            f"(--fmt {other[p.suffix]}) or another name"
        )
    if fmt == "ros1":
        p = p if p.suffix == ".bag" else p.with_name(p.name + ".bag")
    elif p.suffix == _STORAGE_SUFFIX[fmt]:
        p = p.with_suffix("")
    if p.exists():
        raise BagFormatError(f"{p} exists; remove it or choose another name")
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise BagFormatError(f"{p}: cannot create its folder {p.parent} ({err})") from err
    return p


class _BagOut:
    """One output bag of any BAG_FORMATS, with message builders from the matching typestore."""

    def __init__(
        self, path: str | Path, fmt: str, tamper: Callable[[str, Any, int], Any] | None = None
    ) -> None:
        self.path, self.ros1 = bag_target(path, fmt), fmt == "ros1"
        self.ts = _typestore(Stores.ROS1_NOETIC if self.ros1 else Stores.ROS2_HUMBLE)
        self.T = self.ts.types
        if self.ros1:
            self.writer: Any = Writer1(self.path)
        else:
            plugin = StoragePlugin.MCAP if fmt == "mcap" else StoragePlugin.SQLITE3
            self.writer = Writer2(self.path, version=9, storage_plugin=plugin)
        self.conns: dict[str, Any] = {}
        self.tamper, self.seq = tamper, 0

    def __enter__(self) -> _BagOut:
        self.writer.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.writer.close()

    def header(self, stamp_ns: int, frame_id: str, seq: int = 0) -> Any:
        sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
        stamp = self.T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec)
        kw = {"seq": seq} if self.ros1 else {}
        return self.T["std_msgs/msg/Header"](stamp=stamp, frame_id=frame_id, **kw)

    def write(self, topic: str, msg: Any, stamp_ns: int) -> None:
        if self.tamper is not None and (msg := self.tamper(topic, msg, self.seq)) is None:
            return
        msgtype = msg.__msgtype__
        if topic not in self.conns:
            self.conns[topic] = self.writer.add_connection(topic, msgtype, typestore=self.ts)
        ser = self.ts.serialize_ros1 if self.ros1 else self.ts.serialize_cdr
        self.writer.write(self.conns[topic], int(stamp_ns), ser(msg, msgtype))


def encode_raw(bgr: np.ndarray, encoding: str) -> tuple[np.ndarray, int]:
    """BGR uint8 as the pixel data of a sensor_msgs/Image in `encoding`: (data, step)."""
    if encoding == "bgr8":
        out = bgr
    elif encoding in ("rgb8", "bgra8", "rgba8"):
        code = {"rgb8": cv2.COLOR_BGR2RGB, "bgra8": cv2.COLOR_BGR2BGRA, "rgba8": cv2.COLOR_BGR2RGBA}
        out = cv2.cvtColor(bgr, code[encoding])
    elif encoding in ("mono8", "mono16"):
        out = cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY)
        out = out.astype(np.uint16) * 257 if encoding == "mono16" else out
    elif encoding == "bgr16":
        out = bgr.astype(np.uint16) * 257
    elif encoding == "bayer_rggb8":  # R at (0, 0), G at (0, 1) and (1, 0), B at (1, 1)
        out = bgr[:, :, 1].copy()
        out[0::2, 0::2] = bgr[0::2, 0::2, 2]
        out[1::2, 1::2] = bgr[1::2, 1::2, 0]
    else:
        raise BagFormatError(f"cannot write encoding {encoding!r}; expected one of {ENCODINGS}")
    out = np.ascontiguousarray(out)
    return out.reshape(-1).view(np.uint8), out.strides[0]


def _image_msg(bag: _BagOut, bgr: np.ndarray, header: Any, image: str, encoding: str) -> Any:
    if image == "compressed":
        ext = ".png" if encoding == "png" else ".jpg"
        ok, buf = cv2.imencode(ext, bgr, [cv2.IMWRITE_JPEG_QUALITY, 95] if ext == ".jpg" else [])
        if not ok:
            raise BagFormatError(f"OpenCV could not encode a {bgr.shape} image as {ext}")
        fmt = "png" if ext == ".png" else "bgr8; jpeg compressed bgr8"
        return bag.T["sensor_msgs/msg/CompressedImage"](header=header, format=fmt, data=buf.ravel())
    data, step = encode_raw(bgr, encoding)
    h, w = bgr.shape[:2]
    return bag.T["sensor_msgs/msg/Image"](
        header=header, height=h, width=w, encoding=encoding, is_bigendian=0, step=step, data=data
    )


def _camera_info(bag: _BagOut, rig: StereoRig, side: str, header: Any) -> Any:
    rect = rig.rectify(0.0)
    cam = rig.left if side == "left" else rig.right
    R, P = (rect.R1, rect.P1) if side == "left" else (rect.R2, rect.P2)
    roi = bag.T["sensor_msgs/msg/RegionOfInterest"](
        x_offset=0, y_offset=0, height=0, width=0, do_rectify=False
    )
    mats = {"D": cam.D, "K": cam.K, "R": R, "P": P}
    mats = {(k if bag.ros1 else k.lower()): np.asarray(v, float).ravel() for k, v in mats.items()}
    return bag.T["sensor_msgs/msg/CameraInfo"](
        header=header,
        height=cam.height,
        width=cam.width,
        distortion_model=cam.distortion_model,
        binning_x=0,
        binning_y=0,
        roi=roi,
        **mats,
    )


def _vec3(bag: _BagOut, v: Any) -> Any:
    return bag.T["geometry_msgs/msg/Vector3"](x=float(v[0]), y=float(v[1]), z=float(v[2]))


def _imu(bag: _BagOut, header: Any, g_imu: np.ndarray) -> Any:
    """An Imu with only linear_acceleration: the specific force at rest, -g [m/s^2]."""
    unknown = np.zeros(9)
    unknown[0] = -1.0  # REP 145: covariance[0] = -1 marks orientation as not provided
    return bag.T["sensor_msgs/msg/Imu"](
        header=header,
        orientation=bag.T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
        orientation_covariance=unknown,
        angular_velocity=_vec3(bag, np.zeros(3)),
        angular_velocity_covariance=np.zeros(9),
        linear_acceleration=_vec3(bag, -GRAVITY_MPS2 * np.asarray(g_imu, float)),
        linear_acceleration_covariance=np.zeros(9),
    )


def write_stereo_bag(
    path: str | Path,
    frames: Iterable[StereoFrame],
    rig: StereoRig | None = None,
    *,
    fmt: str = "mcap",
    image: str = "raw",
    encoding: str = "bgr8",
    namespace: str = "/stereo",
    R_imu_cam: np.ndarray | None = None,
    right_offset_ns: int = 0,
    drop_right: Iterable[int] = (),
    joint_names: tuple[str, ...] = ARM_JOINT_NAMES,
    tamper: Callable[[str, Any, int], Any] | None = None,
) -> Path:
    """Write frames as a ROS stereo recording; returns the bag path.

    Args:
        path: the .bag file (ros1) or the ROS 2 bag folder (sqlite3, mcap); must not exist.
        frames: the pairs, in time order; q_arm goes to /joint_states, gravity_cam to /imu/data.
        rig: the calibration written as camera_info on both sides (None: no camera_info).
        fmt: "ros1", "sqlite3" or "mcap".
        image: "raw" (sensor_msgs/Image) or "compressed" (CompressedImage on
            `<image topic>/compressed`).
        encoding: raw: one of ENCODINGS; compressed: "jpeg" (quality 95) or "png" (lossless).
        namespace: the stereo namespace (`<ns>/left/image_raw`, `<ns>/left/camera_info`, ...).
        R_imu_cam: (3, 3) rotation of `cam` into the IMU axes (default identity: IMU = cam axes).
        right_offset_ns: added to every right stamp (to test the matching tolerance).
        drop_right: seq numbers whose right image is left out (to test unmatched frames).
        joint_names: names of the seven arm joints in the JointState.
        tamper: called as tamper(topic, message, seq) before each message is written; returns
            the message to write, or None to leave it out (to write faulty bags for tests).
    """
    if image not in ("raw", "compressed"):
        raise BagFormatError(f"image {image!r}: expected 'raw' or 'compressed'")
    R = np.eye(3) if R_imu_cam is None else np.asarray(R_imu_cam, float)
    drop = set(drop_right)
    suffix = "/compressed" if image == "compressed" else ""
    with _BagOut(path, fmt, tamper) as bag:
        for frame in frames:
            t, bag.seq = frame.stamp_ns, frame.seq
            for side, bgr in (("left", frame.left), ("right", frame.right)):
                if side == "right" and frame.seq in drop:
                    continue
                ts = t + (right_offset_ns if side == "right" else 0)
                frame_id = f"{namespace.strip('/')}_{side}_optical"
                h = bag.header(ts, frame_id, frame.seq)
                msg = _image_msg(bag, bgr, h, image, encoding)
                bag.write(f"{namespace}/{side}/image_raw{suffix}", msg, ts)
                if rig is not None:
                    bag.write(
                        f"{namespace}/{side}/camera_info", _camera_info(bag, rig, side, h), ts
                    )
            if frame.q_arm is not None:
                js = bag.T["sensor_msgs/msg/JointState"](
                    header=bag.header(t, "", frame.seq),
                    name=list(joint_names),
                    position=np.asarray(frame.q_arm, float),
                    velocity=np.zeros(0),
                    effort=np.zeros(0),
                )
                bag.write("/joint_states", js, t)
            if frame.gravity_cam is not None:
                bag.write("/imu/data", _imu(bag, bag.header(t, "imu"), R @ frame.gravity_cam), t)
    return bag.path


def result_to_pose_stamped(
    result: Mapping[str, Any], stamp_ns: int, frame_id: str, typestore: Any, seq: int = 0
) -> Any:
    """geometry_msgs/PoseStamped of a result's T_cam_pipe in `frame_id`; None without a pose."""
    T = result.get("T_cam_pipe")
    if T is None:
        return None
    T = np.asarray(T, float).reshape(4, 4)
    x, y, z, w = quat_xyzw(T[:3, :3])
    types = typestore.types
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    stamp = types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec)
    kw = {"seq": seq} if "seq" in types["std_msgs/msg/Header"].__dataclass_fields__ else {}
    header = types["std_msgs/msg/Header"](stamp=stamp, frame_id=frame_id, **kw)
    pose = types["geometry_msgs/msg/Pose"](
        position=types["geometry_msgs/msg/Point"](x=T[0, 3], y=T[1, 3], z=T[2, 3]),
        orientation=types["geometry_msgs/msg/Quaternion"](x=x, y=y, z=z, w=w),
    )
    return types["geometry_msgs/msg/PoseStamped"](header=header, pose=pose)


def _status(bag: _BagOut, row: Mapping[str, Any]) -> Any:
    """DiagnosticStatus of a row: OK with a pose, WARN without, ERROR for a skipped pair."""
    has_pose = row.get("T_cam_pipe") is not None
    detected = bool(row.get("detected"))
    diag = row.get("diagnostics") or {}
    failed = diag.get("failed_stage") if isinstance(diag, Mapping) else None
    text = "pose" if has_pose else ("axis only" if detected else f"no pipe ({failed or 'none'})")
    fault = isinstance(diag, Mapping) and isinstance(diag.get("fault"), Mapping)
    if fault:
        text = f"skipped: {diag.get('reason')}"
    kv = bag.T["diagnostic_msgs/msg/KeyValue"]
    values = [kv(key="detected", value=str(detected).lower()), kv(key="seq", value=str(row["seq"]))]
    for key in ("axis_point", "axis_dir", "end_point", "radius", "calib_sha256"):
        if row.get(key) is not None:
            values.append(kv(key=key, value=str(row[key])))
    status = bag.T["diagnostic_msgs/msg/DiagnosticStatus"]
    return status(
        level=2 if fault else (0 if has_pose else 1),
        name="pipevision",
        message=text,
        hardware_id="",
        values=values,
    )


def write_pose_bag(
    path: str | Path,
    rows: Iterable[Mapping[str, Any]],
    fmt: str,
    frame_id: str | None = None,
    provenance: Mapping[str, Any] | None = None,
) -> tuple[Path, int]:
    """Write the PoseStamped (POSE_TOPIC) and status (STATUS_TOPIC) of result rows.

    `frame_id` (the left image's, from the input bag) wins over a row's own, then "cam".
    `provenance` (the run's manifest record) goes, as JSON, into one std_msgs/String on
    PROVENANCE_TOPIC at the first row's stamp; each status carries its row's calib_sha256.

    Returns:
        (path, number of poses written).
    """
    n = 0
    rows = sorted(rows, key=lambda r: int(r["stamp_ns"]))
    with _BagOut(path, fmt) as bag:
        if provenance is not None:
            text = json.dumps(provenance, separators=(",", ":"))
            t0 = int(rows[0]["stamp_ns"]) if rows else 1
            bag.write(PROVENANCE_TOPIC, bag.T["std_msgs/msg/String"](data=text), t0)
        for row in rows:
            t = int(row["stamp_ns"])
            frame = str(frame_id or row.get("frame_id") or "cam")
            msg = result_to_pose_stamped(row, t, frame, bag.ts, int(row["seq"]))
            if msg is not None:
                bag.write(POSE_TOPIC, msg, t)
                n += 1
            bag.write(STATUS_TOPIC, _status(bag, row), t)
    return bag.path, n


def truth_path(bag: str | Path) -> Path:
    """The truth sidecar of a sample bag: `<bag>.truth.jsonl` beside it."""
    bag = Path(bag)
    return bag.with_name(bag.name + ".truth.jsonl")
