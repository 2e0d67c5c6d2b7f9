"""Which topics of a bag hold the stereo pair, its camera_info, the joint states and the IMU.

Found without flags when they follow the ROS conventions: a pair of image topics that differ only
in `left` / `right` (`/stereo/left/image_raw`, `/stereo/right/image_raw`), each image's
`camera_info` beside it (`<ns>/left/camera_info`), image_transport's `<image topic>/compressed`
for CompressedImage, `/joint_states`, `/imu/data` and `/odom` (nav_msgs/Odometry). Any of them
can be named explicitly.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass

from pipevision.errors import BagFormatError

IMAGE = "sensor_msgs/msg/Image"
COMPRESSED = "sensor_msgs/msg/CompressedImage"
CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
JOINT_STATE = "sensor_msgs/msg/JointState"
IMU = "sensor_msgs/msg/Imu"
ODOMETRY = "nav_msgs/msg/Odometry"
# Preference among image topic names (lower is better): unrectified first, the pipeline
# undistorts itself; rectified images are taken only when nothing else is there.
_NAME_RANK = (("image_raw", 0), ("image_color", 1), ("image", 2), ("image_mono", 3))
_SIDE = re.compile("left", re.IGNORECASE)
_OTHER_SIDE = re.compile("right", re.IGNORECASE)


@dataclass(frozen=True)
class BagTopics:
    """The topics to read; None where the bag has no such topic."""

    left: str  # left image (Image or CompressedImage)
    right: str  # right image
    left_info: str | None = None  # left sensor_msgs/CameraInfo
    right_info: str | None = None
    joints: str | None = None  # sensor_msgs/JointState with the arm joints
    imu: str | None = None  # sensor_msgs/Imu (gravity from linear_acceleration)
    odom: str | None = None  # nav_msgs/Odometry (the camera's motion, for the line tracking)


def _rank(topic: str, msgtype: str) -> tuple[int, int, str]:
    base = topic.removesuffix("/compressed")
    leaf = base.rsplit("/", 1)[-1].lower()
    name = next((r for n, r in _NAME_RANK if leaf == n), 5 if "rect" in leaf else 4)
    return (int(msgtype == COMPRESSED), name, topic)


def _swap_side(topic: str, side: re.Pattern[str], to: str) -> str:
    def swap(m: re.Match[str]) -> str:
        s = m.group(0)
        return to.upper() if s.isupper() else (to.title() if s[0].isupper() else to)

    return side.sub(swap, topic)


def _to_right(topic: str) -> str:
    """The right-camera twin of a left topic name (case kept: left->right, LEFT->RIGHT)."""
    return _swap_side(topic, _SIDE, "right")


def _to_left(topic: str) -> str:
    """The left-camera twin of a right topic name (case kept: right->left, RIGHT->LEFT)."""
    return _swap_side(topic, _OTHER_SIDE, "left")


def info_topic(image_topic: str) -> str:
    """The camera_info topic beside an image topic (`/a/left/image_raw[/compressed]`)."""
    base = image_topic.removesuffix("/compressed")
    return base.rsplit("/", 1)[0] + "/camera_info"


def describe_topics(types: Mapping[str, str | None], counts: Mapping[str, int] | None) -> str:
    """One line per topic: name, type and message count, for error messages."""
    if not types:
        return "  (no topics)"
    return "\n".join(
        f"  {t}  [{types[t]}]" + (f"  {counts[t]} msgs" if counts and t in counts else "")
        for t in sorted(types)
    )


def _pick(types: Mapping[str, str | None], msgtype: str, preferred: str) -> str | None:
    found = sorted(t for t, ty in types.items() if ty == msgtype)
    if preferred in found:
        return preferred
    tail = [part for part in preferred.split("/") if part]
    ends = [t for t in found if t.split("/")[-len(tail) :] == tail]
    if len(ends) == 1:
        return ends[0]
    return found[0] if len(found) == 1 else None


def _no_pair_message(types: Mapping[str, str | None], where: str, listing: str) -> str:
    """Why no stereo pair was found: no topics at all, no image topics, or no left/right pair."""
    if not types:
        return (
            f"{where}: the bag holds no messages (no topics at all): nothing was recorded; "
            "record the stereo cameras' topics (e.g. `rosbag record /stereo/left/image_raw "
            "/stereo/right/image_raw /stereo/left/camera_info /stereo/right/camera_info`)"
        )
    images = sorted(t for t, ty in types.items() if ty in (IMAGE, COMPRESSED))
    if not images:
        return (
            f"{where}: the bag holds no camera images (no sensor_msgs/Image or CompressedImage "
            "topic); pipevision needs a stereo recording: two image topics such as "
            f"/stereo/left/image_raw and /stereo/right/image_raw. The bag has:\n{listing}"
        )
    return (
        f"{where}: no stereo pair of image topics found among {', '.join(images)} (expected "
        "two topics of one type whose names differ only in left/right, e.g. "
        "/stereo/left/image_raw and /stereo/right/image_raw); name them with --left and "
        f"--right. The bag has:\n{listing}"
    )


def discover_topics(
    types: Mapping[str, str | None],
    *,
    left: str | None = None,
    right: str | None = None,
    left_info: str | None = None,
    right_info: str | None = None,
    joints: str | None = None,
    imu: str | None = None,
    odom: str | None = None,
    counts: Mapping[str, int] | None = None,
    where: str = "bag",
) -> BagTopics:
    """Pick the topics to read from a bag's {topic: msgtype}; explicit names win.

    Raises:
        BagFormatError: no stereo pair, an ambiguous pair, or a named topic that is not there
            or has the wrong type (the message lists the bag's topics).
    """
    listing = describe_topics(types, counts)

    def check(name: str | None, allowed: tuple[str, ...], what: str) -> None:
        if name is not None and types.get(name) not in allowed:
            got = "not in the bag" if name not in types else f"a {types[name]}"
            raise BagFormatError(
                f"{where}: {what} topic {name!r} is {got}, expected {' or '.join(allowed)}; "
                f"the bag has:\n{listing}"
            )

    images = (IMAGE, COMPRESSED)
    if left is not None or right is not None:
        left = left if left is not None else _to_left(str(right))
        right = right if right is not None else _to_right(left)
        check(left, images, "left image")
        check(right, images, "right image")
        if left == right:
            raise BagFormatError(
                f"{where}: the left and right image topics are both {left!r}; a stereo pair "
                "needs two topics: name the other with --left / --right"
            )
    else:
        pairs = sorted(
            _rank(t, str(ty))
            for t, ty in types.items()
            if ty in images
            and _SIDE.search(t)
            and not t.endswith("compressedDepth")
            and types.get(_to_right(t)) == ty
        )
        if not pairs:
            raise BagFormatError(_no_pair_message(types, where, listing))
        best = [p for p in pairs if p[:2] == pairs[0][:2]]
        if len(best) > 1:
            names = ", ".join(p[2] for p in best)
            raise BagFormatError(
                f"{where}: several stereo pairs fit equally well ({names}); pick one with --left"
            )
        left = pairs[0][2]
        right = _to_right(left)
    for name, what in ((left_info, "left camera_info"), (right_info, "right camera_info")):
        check(name, (CAMERA_INFO,), what)
    check(joints, (JOINT_STATE,), "joint state")
    check(imu, (IMU,), "IMU")
    check(odom, (ODOMETRY,), "odometry")
    if left_info is None and types.get(info_topic(left)) == CAMERA_INFO:
        left_info = info_topic(left)
    if right_info is None and types.get(info_topic(right)) == CAMERA_INFO:
        right_info = info_topic(right)
    return BagTopics(
        left=left,
        right=right,
        left_info=left_info,
        right_info=right_info,
        joints=joints if joints is not None else _pick(types, JOINT_STATE, "/joint_states"),
        imu=imu if imu is not None else _pick(types, IMU, "/imu/data"),
        odom=odom if odom is not None else _pick(types, ODOMETRY, "/odom"),
    )
