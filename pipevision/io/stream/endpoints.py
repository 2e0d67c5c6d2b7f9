"""ZeroMQ endpoints: the forms pipevision accepts, and a PUB socket bound to one.

`check_endpoint` needs no ZeroMQ (the command line checks an endpoint before anything runs);
`bind_publisher` imports it when it binds. Every publisher of the package (poses, references,
states, sim frames) binds through `bind_publisher`: the same checks, the same errors.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

from pipevision.errors import ConfigError, OutputError

if TYPE_CHECKING:
    import zmq


def check_endpoint(endpoint: str) -> str:
    """The endpoint, checked: `tcp://HOST:PORT` (PORT 1-65535 or `*`), `ipc://PATH`, `inproc://NAME`.

    Raises:
        ConfigError: another scheme, no port, or a port out of range (ZeroMQ would bind a
            random port for 99999 and report success).
    """
    scheme, sep, rest = endpoint.partition("://")
    if not sep or scheme not in ("tcp", "ipc", "inproc") or not rest:
        raise ConfigError(
            f"endpoint {endpoint!r}: expected tcp://HOST:PORT, ipc://PATH or inproc://NAME, "
            "e.g. tcp://127.0.0.1:5556"
        )
    if scheme == "tcp":
        host, colon, port = rest.rpartition(":")
        ok = bool(colon and host) and (port == "*" or (port.isdigit() and 1 <= int(port) <= 65535))
        if not ok:
            raise ConfigError(
                f"endpoint {endpoint!r}: expected tcp://HOST:PORT with PORT 1-65535 (or * for a "
                f"free one), got {repr(port) if colon else 'no port'}"
            )
        parts = host.split(".")
        if len(parts) == 4 and all(x.isdigit() for x in parts) and max(map(int, parts)) > 255:
            raise ConfigError(f"endpoint {endpoint!r}: {host} is not an IPv4 address (0-255 each)")
    if scheme == "ipc" and len(rest.encode()) > _IPC_PATH_MAX:
        raise ConfigError(
            f"endpoint ipc://...: its path is {len(rest.encode())} bytes, at most {_IPC_PATH_MAX} "
            "fit a Unix socket: use a shorter path (e.g. under /tmp)"
        )
    return endpoint


_IPC_PATH_MAX = 107  # bytes of a Unix socket's path (sockaddr_un.sun_path less its NUL)


def _check_ipc_free(endpoint: str, what: str) -> None:
    """OutputError when another process listens on this ipc:// path (ZeroMQ would steal it)."""
    import socket
    from pathlib import Path

    path = endpoint[len("ipc://") :]
    if not Path(path).exists():
        return
    probe = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    try:
        probe.connect(path)
    except OSError:
        return  # a stale socket file: nobody listens, binding replaces it
    finally:
        probe.close()
    raise OutputError(
        f"cannot bind the {what} publisher to {endpoint}: another process is publishing there; "
        "stop it or pick another ipc:// path"
    )


def bind_publisher(
    context: zmq.Context,
    endpoint: str,
    what: str,
    linger_ms: int,
    hwm: int | None = None,
    retry_s: float = 0.0,
) -> zmq.Socket:
    """A PUB socket bound to `endpoint` (checked first: `check_endpoint`, a busy ipc:// path).

    A tcp port still held by a publisher that just closed is retried for `retry_s`.

    Raises:
        ConfigError: a malformed endpoint.
        OutputError: the endpoint cannot be bound (`what` names the publisher).
    """
    import zmq

    check_endpoint(endpoint)
    if endpoint.startswith("ipc://"):
        _check_ipc_free(endpoint, what)
    sock = context.socket(zmq.PUB)
    if hwm is not None:
        sock.setsockopt(zmq.SNDHWM, hwm)
    sock.setsockopt(zmq.LINGER, linger_ms)
    deadline = time.monotonic() + retry_s
    while True:
        try:
            sock.bind(endpoint)
            return sock
        except zmq.ZMQError as err:
            if err.errno == zmq.EADDRINUSE and time.monotonic() < deadline:
                time.sleep(0.05)
                continue
            sock.close(0)
            raise OutputError(
                f"cannot bind the {what} publisher to {endpoint} ({err}); "
                "pick a free port (tcp://127.0.0.1:*) or another ipc:// path"
            ) from err
