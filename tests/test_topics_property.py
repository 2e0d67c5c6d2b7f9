"""Topic discovery on any bag listing: a valid topic set or a PipevisionError, nothing else."""

from __future__ import annotations

from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from pipevision.errors import BagFormatError, PipevisionError
from pipevision.io.bags.topics import (
    CAMERA_INFO,
    COMPRESSED,
    IMAGE,
    IMU,
    JOINT_STATE,
    BagTopics,
    discover_topics,
)

IMAGES = (IMAGE, COMPRESSED)
TYPES = st.one_of(
    st.sampled_from([IMAGE, COMPRESSED, CAMERA_INFO, JOINT_STATE, IMU, "std_msgs/msg/String"]),
    st.text(max_size=30),
    st.none(),
)
SEGMENT = st.one_of(
    st.sampled_from(["stereo", "cam", "left", "right", "LEFT", "Right", "leftcam", "l", "r"]),
    st.sampled_from(["image_raw", "image_color", "image", "image_rect", "camera_info"]),
    st.sampled_from(["compressed", "compressedDepth", "joint_states", "imu", "data", ""]),
    st.text(max_size=8),
)
CONVENTIONAL = st.lists(SEGMENT, min_size=1, max_size=4).map(lambda p: "/" + "/".join(p))
NAMES = st.one_of(CONVENTIONAL, st.text(max_size=40))


@st.composite
def listings(draw):
    """A bag's {topic: type} with stereo-like names, plus optional counts and explicit names."""
    names = draw(st.lists(NAMES, max_size=12))
    types = {n: draw(TYPES) for n in names}
    if draw(st.booleans()) and types:  # the twin of a topic: left <-> right, same type
        t = draw(st.sampled_from(sorted(types)))
        twin = t.replace("left", "right") if "left" in t else t.replace("right", "left")
        types[twin] = types[t]
    pool = st.one_of(st.none(), st.sampled_from(sorted(types) or [""]), st.text(max_size=20))
    keys = ("left", "right", "left_info", "right_info", "joints", "imu")
    explicit = {k: draw(pool) for k in keys if draw(st.booleans())}
    counts = draw(
        st.one_of(
            st.none(), st.dictionaries(st.sampled_from(sorted(types) or ["x"]), st.integers(0, 9))
        )
    )
    return types, explicit, counts


def _check_valid(t: BagTopics, types: dict, explicit: dict) -> None:
    assert t.left != t.right, "a stereo pair of one topic with itself"
    assert types.get(t.left) in IMAGES and types.get(t.right) in IMAGES
    for name, msgtype in (
        (t.left_info, CAMERA_INFO),
        (t.right_info, CAMERA_INFO),
        (t.joints, JOINT_STATE),
        (t.imu, IMU),
    ):
        assert name is None or types.get(name) == msgtype
    for key, value in explicit.items():
        if value is not None:
            assert getattr(t, key) == value  # an explicit name is taken as given


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(listings())
@example(
    (
        {"/stereo/right/image_raw": IMAGE, "/stereo/left/image_raw": IMAGE},
        {"right": "/stereo/right/image_raw"},
        None,
    )
)
@example(({"/cam/image": IMAGE}, {"left": "/cam/image"}, None))
@example(({"/a/left/x": IMAGE, "/a/right/x": IMAGE}, {}, {"/other": 3}))
def test_any_listing_gives_topics_or_a_pipevision_error(case):
    types, explicit, counts = case
    try:
        topics = discover_topics(types, counts=counts, where="bag.bag", **explicit)
    except PipevisionError as err:
        assert isinstance(err, BagFormatError) and str(err).startswith("bag.bag: ")
        return
    _check_valid(topics, types, explicit)


def test_a_right_topic_alone_gives_its_left_twin():
    types = {"/stereo/left/image_raw": IMAGE, "/stereo/right/image_raw": IMAGE}
    t = discover_topics(types, right="/stereo/right/image_raw")
    assert (t.left, t.right) == ("/stereo/left/image_raw", "/stereo/right/image_raw")
    t = discover_topics({"/S/LEFT/img": IMAGE, "/S/RIGHT/img": IMAGE}, right="/S/RIGHT/img")
    assert t.left == "/S/LEFT/img"
