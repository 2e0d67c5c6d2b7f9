"""Bag messages as views of their chunk, read with the GIL released.

rosbags hands out every message as fresh `bytes`: a ROS 1 message is read into its chunk and
copied from the chunk into its own buffer, an mcap message once more, and those copies run
under the GIL (Python's BytesIO). For a raw 1292x964 pair that is ~15-20 MB of copying per
pair on the thread that reads ahead of the pipeline, and the pipeline's thread waits for the
GIL meanwhile. `message_views(reader, connections)` yields what
`AnyReader.messages(connections=...)` yields, (connection, bag stamp, data), with `data` a
memoryview of its chunk: each chunk is read with one `os.preadv` into a numpy buffer (the
kernel copies while the GIL is free; glibc reuses the freed buffers, `keep_large_buffers`),
decompressed with rosbags' own decompressors when compressed, and its messages are views of
it. The views (and the image arrays rosbags' deserialisers make of them) keep their chunk's
buffer alive, no longer.

- ROS 1 .bag: every chunk (none, bz2, lz4), in rosbags' order (the connections' indexes
  merged by stamp), each record checked against its chunk, its header stamp against the index.
- ROS 2, one indexed mcap file (a bag folder or a bare .mcap) with no per-message or per-file
  compression: every chunk (none, lz4, zstd), its size and CRC checked by rosbags' `decompress`;
  a chunk's messages sorted by stamp and merged across chunks by (stamp, chunk offset) as
  rosbags does, within the chunk index's time range; the file's channels matched to the
  reader's connections by rosbags' rule (topic, type, ext and digest; the first that matches).

A bag cut short after it was opened is a ReaderError ("truncated"), never a crash: the file is
read by its descriptor (the one the reader opened: a file replaced at the path since is not
read with the old index), never mapped. Anything else (sqlite3, several files, an mcap without
a chunk index, message or file compression, a platform without `os.preadv`) returns None: the
caller reads through rosbags. The readers' own tables are used (ROS 1: chunks and
per-connection indexes; mcap: the chunk index; rosbags 0.11's attributes); a reader without
them (another rosbags version) also gets None, never a wrong read.
`tests/test_bag_views.py` compares every message, connection and stamp with rosbags' reading.
"""

from __future__ import annotations

import heapq
import os
import struct
from collections.abc import Iterator, Sequence
from typing import Any, cast

import numpy as np
from rosbags.rosbag1.reader import ReaderError as Ros1ReaderError
from rosbags.rosbag1.reader import decompressors
from rosbags.rosbag2.errors import ReaderError as Ros2ReaderError
from rosbags.rosbag2.storage_mcap import decompress

View = tuple[Any, int, memoryview]

_U32 = struct.Struct("<I")
_U64 = struct.Struct("<Q")
_TIME = struct.Struct("<II")  # ROS 1 time: sec, nsec
_MCAP_MESSAGE = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time
_OP_MSG_DATA, _OP_CONNECTION = 2, 7  # ROS 1 record ops
_MCAP_OP_MESSAGE = 0x05
_MCAP_CHUNK_HEAD = 9 + 40  # op, record length; start, end, uncompressed size, crc, string length


def message_views(reader: Any, connections: Sequence[Any]) -> Iterator[View] | None:
    """(connection, stamp, memoryview) of `connections` in bag order, or None (module docstring).

    Args:
        reader: an opened `rosbags.highlevel.AnyReader` of one bag.
        connections: the reader's connections to read (not empty).
    """
    subs = getattr(reader, "readers", None)
    if not connections or subs is None or len(subs) != 1 or not hasattr(os, "preadv"):
        return None
    try:
        if getattr(reader, "is2", False):
            return _mcap_views(subs[0], connections)
        return _ros1_views(subs[0], connections)
    except (AttributeError, KeyError, TypeError, OSError, ValueError):  # not the layout known here
        return None


def read_at(fd: int, offset: int, size: int, error: type[Exception]) -> memoryview:
    """`size` bytes of the file at `offset`, read with the GIL released; short: `error`."""
    buf = np.empty(size, np.uint8)
    done = 0
    while done < size:
        n = os.preadv(fd, [buf[done:].data], offset + done)
        if n <= 0:
            raise error(
                f"the bag ends {size - done} bytes short of a record at byte {offset}: the file "
                "is truncated (cut while being read, or copied incompletely)"
            )
        done += n
    buf.flags.writeable = False  # as rosbags' bytes: the images made of it are read-only
    return buf.data


# -- ROS 1 ------------------------------------------------------------------------------------


def _ros1_views(rd: Any, connections: Sequence[Any]) -> Iterator[View]:
    indexes = [rd.indexes[c.id] for c in connections]
    connmap = {c.id: c for c in rd.connections}
    return _ros1_records(rd.bio.fileno(), rd.chunks, connmap, indexes)


def _ros1_records(
    fd: int, chunks: dict[int, Any], connmap: dict[int, Any], indexes: list[list[Any]]
) -> Iterator[View]:
    current: tuple[int, memoryview] | None = None
    for entry in heapq.merge(*indexes):
        if current is None or current[0] != entry.chunk_pos:  # as rosbags: the last chunk kept
            ch = chunks[entry.chunk_pos]
            data = read_at(fd, ch.datapos, ch.datasize, Ros1ReaderError)
            current = (entry.chunk_pos, _ros1_decompressed(ch, data))
        buf = current[1]
        pos, end = entry.offset, len(buf)
        while True:  # connection records may precede the message (as rosbags skips them)
            op, conn, stamp, pos = _ros1_header(buf, pos, end)
            size, pos = _sized(buf, pos, end)
            if op != _OP_CONNECTION:
                break
            pos += size
        if op != _OP_MSG_DATA or conn not in connmap:
            raise Ros1ReaderError("Expected to find message data.")
        if stamp != entry.time:
            raise Ros1ReaderError(
                f"a message's stamp {stamp} ns differs from its index's {entry.time} ns: the "
                "index does not match the data (`rosbag reindex` repairs it)"
            )
        yield connmap[conn], entry.time, buf[pos : pos + size]


def _ros1_decompressed(ch: Any, data: memoryview) -> memoryview:
    if ch.decompressor is decompressors["none"]:
        return data
    return memoryview(ch.decompressor(data.tobytes()))


def _sized(buf: memoryview, pos: int, end: int) -> tuple[int, int]:
    """(length, position after it) of the uint32 length at `pos`, the record within `end`."""
    if pos + 4 > end:
        raise Ros1ReaderError("Record length could not be read: it lies past its chunk.")
    (size,) = _U32.unpack_from(buf, pos)
    if pos + 4 + size > end:
        raise Ros1ReaderError("Message record exceeds its chunk.")
    return size, pos + 4


def _ros1_header(buf: memoryview, pos: int, end: int) -> tuple[int, int, int, int]:
    """(op, conn or -1, time in ns or -1, position after the header) of the header at `pos`."""
    length, pos = _sized(buf, pos, end)
    stop = pos + length
    op, conn, stamp = -1, -1, -1
    while pos < stop:
        size, pos = _sized(buf, pos, stop)
        field = buf[pos : pos + size]
        pos += size
        if field[:3] == b"op=" and size == 4:
            op = field[3]
        elif field[:5] == b"conn=" and size == 9:
            (conn,) = _U32.unpack_from(field, 5)
        elif field[:5] == b"time=" and size == 13:
            sec, nsec = _TIME.unpack_from(field, 5)
            stamp = sec * 1_000_000_000 + nsec
    return op, conn, stamp, stop


# -- mcap (ROS 2) -------------------------------------------------------------------------------


def _mcap_views(rd: Any, connections: Sequence[Any]) -> Iterator[View] | None:
    if rd.compression_mode not in (None, "", "none"):  # per message or per file: rosbags
        return None
    folder = hasattr(rd.storage, "storages")
    storages = rd.storage.storages if folder else [rd.storage]
    if len(storages) != 1:
        return None
    storage = storages[0]
    if type(storage).__name__ != "McapReader" or not storage.chunks:
        return None
    if folder:  # the file's channels matched to the folder's connections as rosbags does
        channels = {}
        for x in storage.connections:
            y = next((y for y in connections if _same_connection(x, y)), None)
            if y is not None:
                channels[x.id] = y
    else:
        channels = {c.id: c for c in connections}
    fd = storage.bio.fileno()
    chunks = [
        _mcap_chunk(fd, ch, channels)
        for ch in storage.chunks
        if any(ch.channel_count.get(cid, 0) for cid in channels)
    ]
    merged = heapq.merge(*chunks, key=lambda m: m[:3])
    return ((c, t, data) for t, _, _, c, data in merged if c is not None)


def _same_connection(x: Any, y: Any) -> bool:
    return bool(
        y.topic == x.topic
        and y.msgtype == x.msgtype
        and y.ext == x.ext
        and (not x.digest or not y.digest or y.digest == x.digest)
    )


def _mcap_chunk(
    fd: int, ch: Any, channels: dict[int, Any]
) -> Iterator[tuple[int, int, int, Any, memoryview]]:
    """The chunk's messages of `channels` sorted by stamp; read when the merge reaches it."""
    yield ch.message_start_time, ch.chunk_start_offset, -1, None, memoryview(b"")  # a marker
    head = read_at(fd, ch.chunk_start_offset + 9 + 24, 4, Ros2ReaderError)
    (crc,) = _U32.unpack_from(head, 0)
    start = ch.chunk_start_offset + _MCAP_CHUNK_HEAD + len(ch.compression.encode())
    data = read_at(fd, start, ch.compressed_size, Ros2ReaderError)
    # rosbags' checks: the size, the CRC (its annotation says bytes; any buffer serves)
    raw = memoryview(decompress(cast(bytes, data), ch.compression, ch.uncompressed_size, crc))
    found = []
    pos, end, k = 0, len(raw), 0
    while pos < end:
        if pos + 9 > end:
            raise Ros2ReaderError("Record header exceeds its chunk.")
        op = raw[pos]
        (size,) = _U64.unpack_from(raw, pos + 1)
        body, pos = pos + 9, pos + 9 + size
        if pos > end:
            raise Ros2ReaderError("Record exceeds its chunk.")
        if op != _MCAP_OP_MESSAGE:
            continue
        if size < 22:
            raise Ros2ReaderError(f"Invalid message record length {size}.")
        channel, _, stamp, _ = _MCAP_MESSAGE.unpack_from(raw, body)
        if channel in channels and ch.message_start_time <= stamp <= ch.message_end_time:
            found.append((stamp, k, channels[channel], body + 22, pos))
            k += 1
    found.sort(key=lambda m: m[0])
    for stamp, k, conn, a, b in found:
        yield stamp, ch.chunk_start_offset, k, conn, raw[a:b]
