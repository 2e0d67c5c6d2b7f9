"""Bag messages as views of the file: an image is not copied out of its chunk.

rosbags hands out every message as fresh `bytes`: a ROS 1 message is copied from the file into
its chunk and from the chunk into its own buffer, an mcap message once more. For a raw
1292x964 pair that is ~15-20 MB of copying per pair, under the GIL, on the thread that reads
ahead of the pipeline. `message_views(reader, connections)` yields what
`AnyReader.messages(connections=...)` yields, (connection, bag stamp, data), with `data` a
memoryview of a read-only mmap of the bag file wherever the message lies in the file as it is:

- a ROS 1 .bag whose chunks are all uncompressed (what `rosbag record` writes by default);
- a ROS 2 bag of one mcap file, indexed, with uncompressed chunks and no per-message or
  per-file compression; each chunk's CRC is checked as rosbags checks it (zlib, GIL released).

The messages come in rosbags' order (by stamp across chunks: index order in ROS 1, a chunk's
messages sorted by stamp in mcap), and the records are checked against their chunk's bounds
(ReaderError otherwise, as rosbags would raise). Anything else (bz2/lz4/zstd chunks, sqlite3,
several files, an mcap without a chunk index) returns None: the caller reads through rosbags.
The deserialised messages' arrays are views too (`numpy.frombuffer` in rosbags' generated
code), read-only, and keep the mapping alive; pages are read when the pipeline first touches
them (a tracked frame reads only its bands' box).

The readers' own tables are used (ROS 1: chunks and per-connection indexes; mcap: the chunk
index): rosbags 0.11's attributes. A reader without them (another rosbags version) also gets
None, never a wrong read; `tests/test_bag_views.py` compares every message with rosbags' own.
"""

from __future__ import annotations

import heapq
import mmap
import struct
import zlib
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

from rosbags.rosbag1.reader import ReaderError as Ros1ReaderError
from rosbags.rosbag2.errors import ReaderError as Ros2ReaderError

View = tuple[Any, int, memoryview]

_U32 = struct.Struct("<I")
_U64 = struct.Struct("<Q")
_MCAP_MESSAGE = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time
_OP_MSG_DATA, _OP_CONNECTION = 2, 7  # ROS 1 record ops
_MCAP_OP_MESSAGE = 0x05


def message_views(reader: Any, connections: Sequence[Any]) -> Iterator[View] | None:
    """(connection, stamp, memoryview) of `connections` in bag order, or None (module docstring).

    Args:
        reader: an opened `rosbags.highlevel.AnyReader` of one bag.
        connections: the reader's connections to read (not empty).
    """
    subs = getattr(reader, "readers", None)
    if not connections or subs is None or len(subs) != 1:
        return None
    try:
        if getattr(reader, "is2", False):
            return _mcap_views(subs[0], connections)
        return _ros1_views(subs[0], connections)
    except (AttributeError, KeyError, TypeError, OSError, ValueError):  # not the layout known here
        return None


def _mapped(path: Path) -> memoryview:
    with open(path, "rb") as f:
        return memoryview(mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ))


# -- ROS 1 ------------------------------------------------------------------------------------


def _ros1_views(rd: Any, connections: Sequence[Any]) -> Iterator[View] | None:
    from rosbags.rosbag1.reader import decompressors

    identity = decompressors["none"]
    if not rd.chunks or any(ch.decompressor is not identity for ch in rd.chunks.values()):
        return None
    indexes = [rd.indexes[c.id] for c in connections]
    return _ros1_records(_mapped(rd.path), rd, {c.id: c for c in rd.connections}, indexes)


def _ros1_records(
    mv: memoryview, rd: Any, connmap: dict[int, Any], indexes: list[list[Any]]
) -> Iterator[View]:
    for entry in heapq.merge(*indexes):
        chunk = rd.chunks[entry.chunk_pos]
        pos, end = chunk.datapos + entry.offset, chunk.datapos + chunk.datasize
        while True:  # connection records may precede the message (as rosbags skips them)
            op, conn, pos = _ros1_header(mv, pos, end)
            (size,) = _U32.unpack_from(mv, pos)
            pos += 4
            if pos + size > end:
                raise Ros1ReaderError("Message record exceeds its chunk.")
            if op != _OP_CONNECTION:
                break
            pos += size
        if op != _OP_MSG_DATA or conn not in connmap:
            raise Ros1ReaderError("Expected to find message data.")
        yield connmap[conn], entry.time, mv[pos : pos + size]


def _ros1_header(mv: memoryview, pos: int, end: int) -> tuple[int, int, int]:
    """(op, conn or -1, position after the header) of the record header at `pos`."""
    (length,) = _U32.unpack_from(mv, pos)
    pos += 4
    stop = pos + length
    if stop > end:
        raise Ros1ReaderError("Header could not be read from file.")
    op, conn = -1, -1
    while pos < stop:
        (size,) = _U32.unpack_from(mv, pos)
        field = mv[pos + 4 : pos + 4 + size]
        pos += 4 + size
        if field[:3] == b"op=" and size == 4:
            op = field[3]
        elif field[:5] == b"conn=" and size == 9:
            (conn,) = _U32.unpack_from(field, 5)
    return op, conn, stop


# -- mcap (ROS 2) -------------------------------------------------------------------------------


def _mcap_views(rd: Any, connections: Sequence[Any]) -> Iterator[View] | None:
    storages = getattr(rd.storage, "storages", [rd.storage])
    if len(storages) != 1 or (rd.compression_mode or "none") not in ("none", ""):
        return None
    storage = storages[0]
    if type(storage).__name__ != "McapReader" or not storage.chunks:
        return None
    if any(ch.compression != "" for ch in storage.chunks):
        return None
    # storage connection id (the mcap channel) -> the reader's connection, as rosbags matches
    channels = {
        x.id: c for x in storage.connections for c in connections
        if x.topic == c.topic and x.msgtype == c.msgtype
    }  # fmt: skip
    if not channels:
        return iter(())
    mv = _mapped(storage.path)
    chunks = [
        _mcap_chunk(mv, ch, channels)
        for ch in storage.chunks
        if any(ch.channel_count.get(cid, 0) for cid in channels)
    ]
    merged = heapq.merge(*chunks, key=lambda m: m[:3])
    return ((c, t, data) for t, _, _, c, data in merged if c is not None)


def _mcap_chunk(
    mv: memoryview, ch: Any, channels: dict[int, Any]
) -> Iterator[tuple[int, int, int, Any, memoryview]]:
    """The chunk's messages of `channels` sorted by stamp; read when the merge reaches it."""
    yield ch.message_start_time, ch.chunk_start_offset, -1, None, mv[:0]  # the merge's marker
    start = ch.chunk_start_offset + 9 + 40 + len(ch.compression)
    end = start + ch.compressed_size
    if ch.compressed_size != ch.uncompressed_size or end > len(mv):
        raise Ros2ReaderError(
            f"Chunk size mismatch: expected {ch.uncompressed_size} bytes, got {ch.compressed_size}."
        )
    (crc,) = _U32.unpack_from(mv, ch.chunk_start_offset + 9 + 24)
    if crc and zlib.crc32(mv[start:end]) != crc:
        raise Ros2ReaderError("Chunk checksum mismatch.")
    found = []
    pos, k = start, 0
    while pos < end:
        op = mv[pos]
        (size,) = _U64.unpack_from(mv, pos + 1)
        body, pos = pos + 9, pos + 9 + size
        if pos > end:
            raise Ros2ReaderError("Record exceeds its chunk.")
        if op == _MCAP_OP_MESSAGE:
            if size < 22:
                raise Ros2ReaderError(f"Invalid message record length {size}.")
            channel, _, stamp, _ = _MCAP_MESSAGE.unpack_from(mv, body)
            if channel in channels:
                found.append((stamp, ch.chunk_start_offset, k, channels[channel], body + 22, pos))
                k += 1
    found.sort(key=lambda m: m[0])
    for stamp, offset, k, conn, a, b in found:
        yield stamp, offset, k, conn, mv[a:b]
