"""Frames read ahead of the pipeline: bag deserialisation in a reader thread, decoding in a pool.

`prefetched(frames)` iterates frames in the background so that reading overlaps with the
pipeline on the caller's thread. `prefetched_pairs(source)` does so for a source with
`pending()` (`BagSource`: the pairs read and deserialised, each a callable that decodes it): one
reader thread reads them and a small thread pool decodes them (cv2.imdecode and the colour
conversions release the GIL). Frames come out in source order; at
most `depth` are decoded or queued ahead (memory stays bounded). An error of the source is
raised in the consumer, after the frames read before it.
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any, Protocol, TypeVar

T = TypeVar("T")
T_co = TypeVar("T_co", covariant=True)


class PendingSource(Protocol[T_co]):
    """A source whose items are read first and decoded later (`BagSource`)."""

    def pending(self) -> Iterable[Callable[[], T_co]]:
        """The items in order, each a callable that decodes it."""
        ...

    @property
    def compressed(self) -> bool:
        """True when decoding is worth a pool (compressed images)."""
        ...


def prefetched(frames: Iterable[T], depth: int = 4) -> Iterator[T]:
    """Iterate `frames` in a reader thread, at most `depth` (>= 1) ahead; in order."""
    return _ahead(frames, depth, None)


def prefetched_pairs(source: PendingSource[T], depth: int = 4, workers: int = 2) -> Iterator[T]:
    """The decoded items of `source`, read and decoded ahead (module docstring), in order.

    Args:
        source: its `pending()` items are read in a thread and decoded by `workers` threads.
        depth: items read ahead at most (>= 1).
        workers: decoding threads (0 for raw images: views of the bag file, no pool needed).
    """
    return decoded(source.pending(), depth, workers if source.compressed else 0)


def decoded(calls: Iterable[Callable[[], T]], depth: int = 4, workers: int = 2) -> Iterator[T]:
    """The results of `calls`, in order.

    They are iterated in a reader thread and called in a pool of `workers` threads, at most
    `depth` ahead; with `workers` 0 they are called in the reader thread itself (cheap calls,
    such as a raw image's view: a hop through a pool would cost more than the call).
    """
    if workers <= 0:
        return _ahead((call() for call in calls), depth, None)
    return _ahead(calls, depth, ThreadPoolExecutor(max_workers=workers))


def _ahead(items: Iterable[Any], depth: int, pool: ThreadPoolExecutor | None) -> Iterator[Any]:
    """Items of `items` read in a thread (with `pool`: each called there, its result)."""
    q: queue.Queue[tuple[str, Any]] = queue.Queue(maxsize=max(1, int(depth)))
    stop = threading.Event()

    def put(item: tuple[str, Any]) -> bool:
        while not stop.is_set():
            try:
                q.put(item, timeout=0.1)
                return True
            except queue.Full:
                pass
        return False

    def run() -> None:
        try:
            for item in items:
                if not put(("future", pool.submit(item)) if pool is not None else ("item", item)):
                    return
            put(("end", None))
        except BaseException as err:  # handed to the consumer
            put(("error", err))

    th = threading.Thread(target=run, name="prefetch-reader", daemon=True)
    th.start()
    try:
        while True:
            kind, value = q.get()
            if kind == "end":
                break
            if kind == "error":
                raise value
            if kind == "future":
                fut: Future[Any] = value
                yield fut.result()
            else:
                yield value
    finally:
        stop.set()
        th.join(timeout=5.0)
        if pool is not None:
            pool.shutdown(wait=True, cancel_futures=True)
