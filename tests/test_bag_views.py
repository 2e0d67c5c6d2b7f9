"""Messages as views of the bag file (`pipevision.io.bags.views`) against rosbags' own reading."""

from __future__ import annotations

import shutil
import struct
import zlib
from pathlib import Path

import numpy as np
import pytest
from conftest import SHARED_DATA, require_shared
from rosbags.highlevel import AnyReader

import pipevision.io.bags.source as bags_module
from pipevision.errors import BagFormatError
from pipevision.io.bags.source import BagSource
from pipevision.io.bags.views import message_views
from pipevision.sim.render.render_source import make_sample_bag

REAL = SHARED_DATA / "real_bags"
N = 3


def _both(bag: Path) -> tuple[list, list | None]:
    """(rosbags' messages, the views or None) of every connection: (id, topic, stamp, bytes)."""
    with AnyReader([bag]) as reader:
        conns = list(reader.connections)
        ref = [(c.id, c.topic, t, bytes(d)) for c, t, d in reader.messages(connections=conns)]
        views = message_views(reader, conns)
        got = None if views is None else [(c.id, c.topic, t, bytes(d)) for c, t, d in views]
    return ref, got


@pytest.fixture(scope="module")
def sample_bags(tmp_path_factory):
    root = tmp_path_factory.mktemp("views")
    kinds = {
        "ros1_raw": ("ros1", "raw"),
        "ros1_jpeg": ("ros1", "compressed"),
        "mcap_raw": ("mcap", "raw"),
        "mcap_jpeg": ("mcap", "compressed"),
        "sqlite3_raw": ("sqlite3", "raw"),
    }
    return {
        k: make_sample_bag(root / (k + (".bag" if f == "ros1" else "")), n=N, fmt=f, image=i)
        for k, (f, i) in kinds.items()
    }


@pytest.mark.parametrize(
    "name", ["example.bag", "example-unsorted-chunks.bag", "example-bz2.bag", "example-lz4.bag"]
)
def test_real_ros1_bags_read_as_views_equal_rosbags(name):
    """Bags from ROS's own recorder (plain, unsorted, bz2 and lz4 chunks): every message,
    connection and stamp as rosbags reads them."""
    ref, got = _both(require_shared(REAL / name))
    assert got is not None, "ROS 1 chunks take the view path"
    assert len(ref) > 0 and got == ref


@pytest.mark.parametrize("key", ["ros1_raw", "ros1_jpeg", "mcap_raw", "mcap_jpeg"])
def test_written_bags_read_as_views_equal_rosbags(sample_bags, key):
    ref, got = _both(sample_bags[key])
    assert got is not None and len(ref) >= 4 * N and got == ref


def test_sqlite3_is_left_to_rosbags(sample_bags):
    ref, got = _both(sample_bags["sqlite3_raw"])
    assert len(ref) >= 4 * N and got is None


@pytest.mark.parametrize("key", ["ros1_raw", "mcap_raw", "mcap_jpeg"])
def test_frames_are_the_same_with_and_without_views(sample_bags, key, monkeypatch):
    """BagSource's frames from the views equal those read through rosbags, bit for bit."""
    fast = list(BagSource(sample_bags[key]))
    monkeypatch.setattr(bags_module, "message_views", lambda reader, conns: None)
    slow = list(BagSource(sample_bags[key]))
    assert len(fast) == len(slow) == N
    for a, b in zip(fast, slow, strict=True):
        assert a.stamp_ns == b.stamp_ns and a.seq == b.seq
        assert np.array_equal(a.left, b.left) and np.array_equal(a.right, b.right)
        assert np.array_equal(a.q_arm, b.q_arm) and np.array_equal(a.gravity_cam, b.gravity_cam)
    if key.endswith("raw"):  # a raw image is a read-only view of its chunk's buffer
        root = fast[0].left
        while isinstance(base := getattr(root.base, "obj", root.base), np.ndarray):
            root = base
        assert not fast[0].left.flags.writeable and root.nbytes > fast[0].left.nbytes


def test_mcap_chunk_checksums_are_checked(tmp_path, sample_bags):
    """A chunk CRC (rosbags writes none; other writers do) is checked as rosbags checks it:
    the right one reads as rosbags reads it, a flipped byte inside the chunk is named."""
    bag = tmp_path / "crc"
    shutil.copytree(sample_bags["mcap_raw"], bag)
    (mcap,) = bag.glob("*.mcap")
    data = bytearray(mcap.read_bytes())
    with AnyReader([bag]) as reader:
        (storage,) = reader.readers[0].storage.storages
        chunk = storage.chunks[0]
    start = chunk.chunk_start_offset + 9 + 40 + len(chunk.compression)
    records = bytes(data[start : start + chunk.compressed_size])
    struct.pack_into("<I", data, chunk.chunk_start_offset + 9 + 24, zlib.crc32(records))
    mcap.write_bytes(bytes(data))
    ref, got = _both(bag)
    assert got is not None and got == ref
    data[start + chunk.compressed_size // 2] ^= 0xFF
    mcap.write_bytes(bytes(data))
    with pytest.raises(BagFormatError, match="checksum"):
        list(BagSource(bag))


def test_ros1_record_past_its_chunk_is_a_bag_format_error(tmp_path, sample_bags):
    """A message length that runs past its chunk is refused, not read from the next chunk."""
    bag = tmp_path / "long.bag"
    shutil.copy(sample_bags["ros1_raw"], bag)
    data = bytearray(bag.read_bytes())
    with AnyReader([bag]) as reader:
        rd = reader.readers[0]
        conn = next(c for c in rd.connections if c.topic.endswith("left/image_raw"))
        entry = rd.indexes[conn.id][0]
        pos = rd.chunks[entry.chunk_pos].datapos + entry.offset
    (hlen,) = struct.unpack_from("<I", data, pos)
    struct.pack_into("<I", data, pos + 4 + hlen, 0x7FFFFFF0)  # the data length
    bag.write_bytes(bytes(data))
    with pytest.raises(BagFormatError, match="exceeds its chunk"):
        list(BagSource(bag))


def _strings(writer, rng, conns, serialize) -> None:
    """120 String messages of 1 B to 200 kB: stamps with ties and backward steps, so that
    chunks overlap in time; round-robin over `conns` (two share a topic)."""
    for i in range(120):
        stamp = 1000 + int(rng.choice([0, 0, 5, -3, 7])) + i // 3 * 10
        writer.write(conns[i % 3], stamp, serialize(str(i) * int(rng.integers(1, 40000))))


def _orders_equal(bag: Path) -> None:
    """Every connection, each topic's first connection alone and each topic alone: as rosbags."""
    with AnyReader([bag]) as reader:
        conns = list(reader.connections)
        subsets = [conns, conns[:1], [c for c in conns if c.topic == "/b"]]
        for sub in subsets:
            ref = [(c.id, t, bytes(d)) for c, t, d in reader.messages(connections=sub)]
            views = message_views(reader, sub)
            assert views is not None
            got = [(c.id, t, bytes(d)) for c, t, d in views]
            assert len(ref) > 0 and got == ref, [c.id for c in sub]


def test_ties_overlapping_chunks_and_shared_topics_read_as_rosbags(tmp_path):
    """Out-of-order stamps, ties, chunks overlapping in time, two connections on one topic
    (ROS 1 callers; ROS 2 QoS), subsets of connections: ROS 1, an mcap folder, a bare .mcap."""
    from rosbags.interfaces import (
        Qos,
        QosDurability,
        QosHistory,
        QosLiveliness,
        QosReliability,
        QosTime,
    )
    from rosbags.rosbag1 import Writer as Writer1
    from rosbags.rosbag2 import StoragePlugin
    from rosbags.rosbag2 import Writer as Writer2
    from rosbags.typesys import Stores, get_typestore

    t = "std_msgs/msg/String"
    ts1 = get_typestore(Stores.ROS1_NOETIC)
    with Writer1(tmp_path / "o.bag") as w:
        w.chunk_threshold = 300_000
        conns = [w.add_connection("/a", t, typestore=ts1, callerid=f"/n{k}") for k in (1, 2)]
        conns.append(w.add_connection("/b", t, typestore=ts1))
        string = ts1.types[t]
        _strings(w, np.random.default_rng(1), conns, lambda x: ts1.serialize_ros1(string(x), t))
    _orders_equal(tmp_path / "o.bag")

    ts2 = get_typestore(Stores.ROS2_HUMBLE)
    zero = QosTime(0, 0)
    qos = Qos(QosHistory.KEEP_LAST, 1, QosReliability.RELIABLE, QosDurability.VOLATILE,
              zero, zero, QosLiveliness.AUTOMATIC, zero, False)  # fmt: skip
    with Writer2(tmp_path / "o2", version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conns = [w.add_connection("/a", t, typestore=ts2)]
        conns.append(w.add_connection("/a", t, typestore=ts2, offered_qos_profiles=[qos]))
        conns.append(w.add_connection("/b", t, typestore=ts2))
        string = ts2.types[t]
        _strings(w, np.random.default_rng(1), conns, lambda x: ts2.serialize_cdr(string(x), t))
    with AnyReader([tmp_path / "o2"]) as reader:
        assert len(reader.readers[0].storage.storages[0].chunks) > 2, "chunks overlap in time"
    _orders_equal(tmp_path / "o2")
    (mcap,) = (tmp_path / "o2").glob("*.mcap")
    shutil.copy(mcap, tmp_path / "bare.mcap")
    _orders_equal(tmp_path / "bare.mcap")


def test_zstd_mcap_chunks_read_as_rosbags(tmp_path):
    """Chunks compressed by the recorder (`ros2 bag record --storage-preset-profile zstd_fast`)."""
    from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin
    from rosbags.rosbag2 import Writer as Writer2
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    t = "std_msgs/msg/String"
    bag = tmp_path / "z"
    w = Writer2(bag, version=9, storage_plugin=StoragePlugin.MCAP)
    w.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    with w:
        c = w.add_connection("/a", t, typestore=ts)
        for i in range(50):
            w.write(c, i, ts.serialize_cdr(ts.types[t](str(i) * (i * 997 % 30000)), t))
    with AnyReader([bag]) as reader:
        storage = reader.readers[0].storage.storages[0]
        assert {ch.compression for ch in storage.chunks} == {"zstd"}
    ref, got = _both(bag)
    assert got is not None and len(ref) == 50 and got == ref


def test_a_bag_cut_short_after_opening_is_a_bag_format_error(tmp_path, sample_bags):
    """Truncated while being read (the index says more than the file holds): a named error,
    the pairs before it kept, not a crash."""
    for key in ("ros1_raw", "mcap_raw"):
        src_bag = sample_bags[key]
        bag = tmp_path / src_bag.name
        (shutil.copy if src_bag.is_file() else shutil.copytree)(src_bag, bag)
        source = BagSource(bag)  # opened: the index read
        data = bag if bag.is_file() else next(bag.glob("*.mcap"))
        with open(data, "r+b") as f:
            f.truncate(data.stat().st_size * 2 // 3)
        got = []
        with pytest.raises(BagFormatError, match="truncated"):
            for frame in source:
                got.append(frame)
        assert len(got) < N, key
