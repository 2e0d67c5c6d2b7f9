"""Messages as views of the bag file (`pipevision.io.bag_views`) against rosbags' own reading."""

from __future__ import annotations

import shutil
import struct
import zlib
from pathlib import Path

import numpy as np
import pytest
from conftest import SHARED_DATA, require_shared
from rosbags.highlevel import AnyReader

import pipevision.io.bags as bags_module
from pipevision.errors import BagFormatError
from pipevision.io.bag_views import message_views
from pipevision.io.bag_writer import make_sample_bag
from pipevision.io.bags import BagSource

REAL = SHARED_DATA / "real_bags"
N = 3


def _both(bag: Path) -> tuple[list, list | None]:
    """(rosbags' messages, the views or None) of every connection: (topic, stamp, bytes)."""
    with AnyReader([bag]) as reader:
        conns = list(reader.connections)
        ref = [(c.topic, t, bytes(d)) for c, t, d in reader.messages(connections=conns)]
        views = message_views(reader, conns)
        got = None if views is None else [(c.topic, t, bytes(d)) for c, t, d in views]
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


@pytest.mark.parametrize("name", ["example.bag", "example-unsorted-chunks.bag"])
def test_real_ros1_bags_read_as_views_equal_rosbags(name):
    """Bags from ROS's own recorder: every message, stamp and byte as rosbags reads them."""
    ref, got = _both(require_shared(REAL / name))
    assert got is not None, "uncompressed ROS 1 chunks take the view path"
    assert len(ref) > 0 and got == ref


@pytest.mark.parametrize("name", ["example-bz2.bag", "example-lz4.bag"])
def test_compressed_chunks_are_left_to_rosbags(name):
    ref, got = _both(require_shared(REAL / name))
    assert len(ref) > 0 and got is None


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
    if key.endswith("raw"):  # a raw image is a read-only view of the mapped file, not a copy
        assert not fast[0].left.flags.writeable and fast[0].left.base is not None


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
