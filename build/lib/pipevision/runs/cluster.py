"""Running campaign trials and bags on a Dask cluster (`distributed`): the glue in one place.

`connect(address)` reaches a running `dask scheduler` (tcp://HOST:PORT), waits for a worker,
checks that every worker runs the same pipevision version and registers `WarmState`, a
WorkerPlugin that builds a worker's expensive state once (robot model, renderer, compiled numba
kernels) before its first task; the per-process caches keep it across tasks
(`pipevision.mission.loop._models` / `_renderer`). `run_tasks` submits one task per item with
Dask `retries`, yields the results as they finish (`as_completed`) and turns a lost scheduler
into an `OutputError`. docs/scale-out.md shows how to start schedulers and workers.

Only this module imports `distributed`; the commands import it when `--scheduler` is given.
"""

from __future__ import annotations

import logging
import re
import threading
import uuid
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from typing import Any

from distributed import Client, as_completed
from distributed.client import FutureCancelledError
from distributed.diagnostics.plugin import WorkerPlugin
from distributed.scheduler import KilledWorker

from pipevision.errors import ConfigError, OutputError

#: tcp://HOST:PORT; HOST a name, an IPv4 address or a bracketed IPv6 address.
_ADDRESS = re.compile(r"^tcp://(?P<host>\[[0-9a-fA-F:.]+\]|[A-Za-z0-9](?:[A-Za-z0-9.-]*))"
                      r":(?P<port>\d{1,5})$")  # fmt: skip
RETRIES = 2  # a task that raised is run again this often (a killed worker's task is always re-run)
CONNECT_TIMEOUT_S = 10.0  # reaching the scheduler
WORKER_WAIT_S = 60.0  # waiting for a first worker to join
_TASK_LOCK = threading.Lock()  # trials share per-process caches: one at a time per process


def check_address(text: str) -> str:
    """`text` if it is a scheduler address tcp://HOST:PORT (PORT 1-65535), else ConfigError."""
    m = _ADDRESS.match(text.strip()) if isinstance(text, str) else None
    if m is None or not 1 <= int(m["port"]) <= 65535:
        raise ConfigError(
            f"expected a Dask scheduler address tcp://HOST:PORT such as tcp://10.0.0.5:8786 "
            f"(the address `dask scheduler` prints), got {text!r}"
        )
    return text.strip()


def probe(address: str, timeout_s: float = 5.0) -> str:
    """`address` if a TCP server listens there (a quick check before any output is written).

    Raises:
        ConfigError: `address` is not tcp://HOST:PORT.
        OutputError: the host is unknown, or nothing accepts a connection at the port.
    """
    import socket

    address = check_address(address)
    host, _, port = address[len("tcp://") :].rpartition(":")
    try:
        with socket.create_connection((host.strip("[]"), int(port)), timeout=timeout_s):
            pass
    except socket.gaierror as err:
        raise OutputError(
            f"--scheduler {address}: unknown host {host!r} ({err.strerror}); pass the address "
            "`dask scheduler` prints"
        ) from err
    except OSError as err:
        raise OutputError(
            f"no Dask scheduler answers at {address} ({err.strerror or type(err).__name__}); "
            "start one with `dask scheduler --port PORT` and pass the address it prints"
        ) from err
    return address


def worker_info() -> dict[str, Any]:
    """The pipevision version and commit a worker runs (sent to every worker by `connect`)."""
    from pipevision.provenance import package_info

    info = package_info()
    return {"version": info["version"], "git_commit": info["git_commit"]}


class WarmState(WorkerPlugin):
    """WorkerPlugin: run `warm()` once when a worker starts (or joins), before its tasks.

    `warm` is a module-level function (sent by reference): it fills the per-process caches the
    tasks use, so that the first task does not pay for the robot model, the renderer and the
    numba kernels, and no later one builds them again.
    """

    name = "pipevision-warm"

    def __init__(self, warm: Callable[..., Any], *args: Any) -> None:
        self.warm = warm
        self.args = args

    async def setup(self, worker: Any) -> None:
        """Called by the worker: build the state in a thread (the worker keeps answering)."""
        import asyncio

        await asyncio.to_thread(self._warm)

    def _warm(self) -> None:
        with _TASK_LOCK:
            self.warm(*self.args)

    def teardown(self, worker: Any) -> None:
        """Nothing to release: the state lives as long as the worker process."""


def _call(fn: Callable[..., Any], args: tuple[Any, ...]) -> Any:
    """The task run on a worker: `fn(*args)`, one at a time per process (shared caches)."""
    with _TASK_LOCK:
        return fn(*args)


@contextmanager
def _quiet() -> Iterator[None]:
    """Keep distributed's client-side log lines (reconnect tracebacks) off the terminal."""
    log = logging.getLogger("distributed")
    level = log.level
    log.setLevel(logging.CRITICAL)
    try:
        yield
    finally:
        log.setLevel(level)


@contextmanager
def connect(
    address: str,
    warm: Callable[..., Any] | None = None,
    warm_args: Sequence[Any] = (),
    *,
    timeout_s: float = CONNECT_TIMEOUT_S,
    wait_workers_s: float = WORKER_WAIT_S,
) -> Iterator[Client]:
    """A Client of the scheduler at `address`, with a worker, the same pipevision everywhere.

    `warm(*warm_args)` is registered as the `WarmState` plugin (run on every worker, now and on
    those joining later). The client is closed on exit.

    Raises:
        ConfigError: `address` is not tcp://HOST:PORT, or a worker runs another pipevision.
        OutputError: no scheduler answers at `address`, or no worker joins in `wait_workers_s`.
    """
    address = probe(address, timeout_s)
    with _quiet():
        try:
            client = Client(address, timeout=timeout_s, set_as_default=False)
        except (OSError, TimeoutError) as err:
            raise OutputError(
                f"no Dask scheduler answers at {address} ({type(err).__name__}: {err}); "
                "start one with `dask scheduler --port PORT` and pass the address it prints"
            ) from err
        try:
            _check_workers(client, address, wait_workers_s)
            if warm is not None:
                client.register_plugin(WarmState(warm, *warm_args), name=WarmState.name)
            yield client
        finally:
            client.close(timeout=5)


def _check_workers(client: Client, address: str, wait_s: float) -> None:
    """OutputError unless a worker joins in `wait_s`; ConfigError unless all run our version."""
    try:
        client.wait_for_workers(1, timeout=wait_s)
    except (OSError, TimeoutError) as err:
        raise OutputError(
            f"the Dask scheduler at {address} has no worker after {wait_s:.0f} s; start "
            f"workers with `dask worker {address} --nthreads 1` (docs/scale-out.md)"
        ) from err
    mine = worker_info()["version"]
    infos = client.run(worker_info, on_error="return")
    bad = {a: i for a, i in infos.items() if not isinstance(i, dict) or i["version"] != mine}
    if bad:
        said = "; ".join(
            f"{a}: {i['version'] if isinstance(i, dict) else f'cannot run pipevision ({i})'}"
            for a, i in sorted(bad.items())
        )
        raise ConfigError(
            f"workers of {address} do not run pipevision {mine}: {said}; install the same "
            "pipevision on every worker (docs/scale-out.md)"
        )


def run_tasks(
    client: Client,
    fn: Callable[..., Any],
    items: Sequence[tuple[Any, ...]],
    *,
    name: str = "pipevision",
    retries: int = RETRIES,
) -> Iterator[tuple[int, Any]]:
    """(index into `items`, `fn(*item)`) for every item, in the order the tasks finish.

    One task per item, submitted with `retries`; a task on a worker that dies is re-run on
    another by the scheduler. Closing the iterator (or an error in the caller's loop) cancels
    the tasks not yet finished.

    Raises:
        OutputError: the connection to the scheduler is lost (the results yielded are kept),
            or a task was on workers that died too often (`distributed.scheduler.allowed-failures`).
        PipevisionError: the error a task raised (after its retries), as it raised it.
    """
    run = uuid.uuid4().hex[:8]
    futures = {
        client.submit(_call, fn, tuple(item), key=f"{name}-{i}-{run}", retries=retries): i
        for i, item in enumerate(items)
    }
    done = 0
    try:
        for fut in as_completed(futures, loop=client.loop):
            try:
                result = fut.result()
            except FutureCancelledError as err:
                if client.status == "running" and "connection-lost" not in str(err):
                    raise OutputError(
                        f"task {futures[fut]} of {len(items)} ({name}) was cancelled on the "
                        f"scheduler ({err}); the results so far are kept"
                    ) from err
                raise _lost(client, done, len(items)) from err
            except KilledWorker as err:
                raise OutputError(
                    f"task {futures[fut]} of {len(items)} ({name}) was on workers that died "
                    f"{err.args[0] if err.args else ''}: look at the workers' logs (memory, "
                    "a crash); the results so far are kept"
                ) from err
            done += 1
            yield futures[fut], result
    finally:
        with _quiet():
            pending = [f for f in futures if not f.done()]
            if pending and client.status == "running":
                client.cancel(pending)


def _lost(client: Client, done: int, total: int) -> OutputError:
    address = getattr(client.scheduler, "address", "the scheduler")
    return OutputError(
        f"lost the connection to the Dask scheduler {address} after {done} of {total} tasks; "
        "what finished is kept: start the scheduler again and rerun the same command to go on"
    )
