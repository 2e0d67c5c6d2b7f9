r"""Stereo frames over ZeroMQ: the simulated plant publishes them, `pipevision stream sim:EP` reads.

A frame message is `b"frame " + JSON + b"\\n" + left bytes + right bytes` (raw BGR, row-major)
with the contract's stamp_ns, seq, frame_id, session (`pipevision.io.stream.messages`) and
`shape` [H, W, 3], `q_arm` (7,) [rad], `gravity_cam` (3,), `T_world_cam` (4, 4) rows (the
left camera's pose from the navigation, for the line tracker's prediction), `render_ns`
(time.time_ns() when the pair was rendered, for the latency chain).

The `sim:ENDPOINT` source of `pipevision stream`: `open_sim_source` (a `SimSource`); the rig of
the plant's frames and the pipeline that `stream` runs on them are the application's
(`pipevision.runs.sim_frames`).
"""

from __future__ import annotations

import time
from collections.abc import Iterator, Mapping
from typing import Any, Self

import numpy as np

from pipevision.errors import ConfigError
from pipevision.io.stream import contract as c
from pipevision.io.stream.contract import MessageError
from pipevision.io.stream.messages import MessagePublisher, MessageSubscriber
from pipevision.stereo import StereoRig
from pipevision.vision.frame import StereoFrame
from pipevision.vision.frame_source import FrameTruth, SkippedPair

FRAME_TOPIC = b"frame "


def publish_frame(pub: MessagePublisher, frame: StereoFrame, render_ns: int) -> dict[str, Any]:
    """Publish one stereo frame (images as raw bytes after the JSON header)."""
    body = {
        "stamp_ns": frame.stamp_ns,
        "frame_id": frame.frame_id,
        "shape": list(frame.left.shape),
        "q_arm": None if frame.q_arm is None else frame.q_arm.tolist(),
        "gravity_cam": None if frame.gravity_cam is None else frame.gravity_cam.tolist(),
        "T_world_cam": None if frame.T_world_cam is None else frame.T_world_cam.tolist(),
        "render_ns": int(render_ns),
    }
    payload = (
        np.ascontiguousarray(frame.left).tobytes() + np.ascontiguousarray(frame.right).tobytes()
    )
    return pub.publish(body, payload=payload, topic=FRAME_TOPIC)


MAX_SIDE_PX = 8192  # an image side beyond this is no camera's


def check_frame(doc: Mapping[str, Any]) -> dict[str, Any]:
    """The checked fields of a frame message (MessageError when it breaks the contract).

    The shape is (H, W, 3) with sides in [1, 8192] and the payload holds exactly two such
    images; the joints, gravity and camera pose are finite, gravity of unit order, the pose
    rigid.
    """
    t = "frame"
    shape = c.vec(doc, "shape", (3,), t)
    if shape[2] != 3 or np.any(shape < 1) or np.any(shape[:2] > MAX_SIDE_PX):
        raise MessageError(f"frame message: shape {shape.tolist()} is not (H, W, 3) of a camera")
    dims = (int(shape[0]), int(shape[1]), 3)
    payload = doc.get("_payload", b"")
    if not isinstance(payload, bytes) or len(payload) != 2 * int(np.prod(dims)):
        raise MessageError(
            f"frame message seq {doc.get('seq')}: expected {2 * int(np.prod(dims))} image bytes "
            f"for two {dims} images, got {len(payload) if isinstance(payload, bytes) else 0}; is "
            "the publisher `pipevision sim plant`?"
        )
    out: dict[str, Any] = {"shape": dims, "stamp_ns": c.integer(doc, "stamp_ns", 0, t)}
    out["seq"] = c.integer(doc, "seq", 0, t)
    out["render_ns"] = c.integer(doc, "render_ns", 0, t)  # (read after the check: bool, 1e300)
    out["frame_id"] = c.text(doc, "frame_id", "cam", t)
    out["q_arm"] = None if doc.get("q_arm") is None else c.vec(doc, "q_arm", (7,), t, 2 * np.pi)
    g = None if doc.get("gravity_cam") is None else c.vec(doc, "gravity_cam", (3,), t, 100.0)
    if g is not None and np.linalg.norm(g) < 1e-3:
        raise MessageError("frame message: gravity_cam has no direction (zero length)")
    out["gravity_cam"] = g
    out["T_world_cam"] = None if doc.get("T_world_cam") is None else c.rigid(doc, "T_world_cam", t)
    return out


def frame_from_message(doc: dict[str, Any], source: str = "sim") -> StereoFrame:
    """The StereoFrame of one received frame message (checked by `check_frame`)."""
    f = check_frame(doc)
    n = int(np.prod(f["shape"]))
    raw = np.frombuffer(doc["_payload"], np.uint8)
    return StereoFrame(
        left=raw[:n].reshape(f["shape"]).copy(),
        right=raw[n:].reshape(f["shape"]).copy(),
        stamp_ns=f["stamp_ns"],
        q_arm=f["q_arm"],
        gravity_cam=f["gravity_cam"],
        seq=f["seq"],
        source=source,
        frame_id=f["frame_id"],
        T_world_cam=f["T_world_cam"],
    )


class SimSource:
    """A `FrameSource` of the frames a `pipevision sim plant` publishes (`sim:ENDPOINT`).

    Iterating yields each new frame in order (newest only when the reader falls behind by more
    than the socket's queue); it ends after `idle_timeout_s` without a frame (`first_timeout_s`
    before the first), or after `n` frames.

    Args:
        endpoint: the plant's endpoint (its `--bind`).
        idle_timeout_s: stop when no frame arrives for this long [s] (the plant stopped).
        first_timeout_s: how long to wait for the first frame [s] (the plant is starting).
        n: stop after this many frames (None: until idle).
        rig: the rig the plant renders with (`pipevision.runs.sim_frames.sim_rig`), or None.
    """

    def __init__(
        self,
        endpoint: str,
        idle_timeout_s: float = 5.0,
        n: int | None = None,
        first_timeout_s: float = 60.0,
        rig: StereoRig | None = None,
    ) -> None:
        self.endpoint, self.idle_timeout_s, self.n = endpoint, idle_timeout_s, n
        self.rig = rig
        self.faults: tuple[SkippedPair, ...] = ()  # a message that breaks the contract raises
        self.truths: Mapping[int, FrameTruth] | None = None  # the plant keeps its truth
        self.first_timeout_s = first_timeout_s
        self._sub = MessageSubscriber(
            endpoint, FRAME_TOPIC, max_age_s=idle_timeout_s, check=check_frame
        )
        self.render_ns: dict[int, int] = {}  # stamp_ns -> render_ns of recent frames

    def __iter__(self) -> Iterator[StereoFrame]:
        """Yield the frames as they arrive."""
        count = 0
        while self.n is None or count < self.n:
            docs = self._next(self.idle_timeout_s if count else self.first_timeout_s)
            if not docs:
                return
            doc = docs[-1]  # behind: the newest pair only, the way a live camera drops frames
            self.render_ns[int(doc["stamp_ns"])] = c.integer(doc, "render_ns", 0, "frame")
            while len(self.render_ns) > 64:
                self.render_ns.pop(next(iter(self.render_ns)))
            yield frame_from_message(doc, f"sim:{self.endpoint}")
            count += 1

    def _next(self, timeout_s: float) -> list[dict[str, Any]]:
        """The accepted frames of the first poll that has any, or [] after `timeout_s`.

        A poll whose messages were all dropped (malformed, old) is not the idle timeout: the
        reading goes on until the deadline (one bad message must not end the stream).
        """
        deadline = time.monotonic() + timeout_s
        while True:
            docs = self._sub.poll(max(0.0, deadline - time.monotonic()))
            if docs or time.monotonic() >= deadline:
                return docs

    def close(self) -> None:
        """Close the socket."""
        self._sub.close()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


SIM_PREFIX = "sim:"


def open_sim_source(
    spec: str, idle_timeout_s: float = 10.0, n: int | None = None, rig: StereoRig | None = None
) -> SimSource:
    """The `SimSource` of `sim:ENDPOINT`: the frames of a `pipevision sim plant --bind ENDPOINT`.

    Raises:
        ConfigError: the endpoint is not one to connect to (`tcp://HOST:PORT`, `ipc://PATH`).
    """
    from pipevision.io.stream.endpoints import check_endpoint

    endpoint = spec[len(SIM_PREFIX) :]
    try:
        check_endpoint(endpoint)
    except ConfigError as err:
        raise ConfigError(
            f"source {spec!r}: after sim: give the plant's --bind endpoint, e.g. "
            f"sim:tcp://127.0.0.1:6000 ({err})"
        ) from None
    if "*" in endpoint:
        raise ConfigError(
            f"source {spec!r}: '*' is for binding; give the host and port the plant printed"
        )
    return SimSource(endpoint, idle_timeout_s=idle_timeout_s, n=n, rig=rig)
