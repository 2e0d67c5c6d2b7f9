"""The `rerun` command around saved recordings: verify, compact, inspect and view them.

`view_recording` runs the rerun viewer (a native window, or a web viewer with its gRPC server)
as a child process in its own process group, and stops that whole group when it returns,
whether the viewer was closed, or `pipevision view` got SIGINT (Ctrl-C) or SIGTERM (a
terminal closing, a supervisor): no server is left holding the ports.
"""

from __future__ import annotations

import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from types import FrameType
from typing import Any
from urllib.parse import quote

from pipevision.errors import OutputError, PipevisionError, UsageError

#: Where a local viewer listens unless asked otherwise (`view_recording(host=...)`).
LOCALHOST = "127.0.0.1"
WEB_PORT, GRPC_PORT = 9090, 9876  # rerun's default ports


def rerun_executable() -> str:
    """The `rerun` binary of this environment (rerun_cli's, beside Python, or on PATH).

    rerun_cli's own binary comes first: the `rerun` script beside Python is a wrapper that
    runs it as a child and does not pass signals on, so stopping the script orphans it.
    """
    try:
        import rerun_cli

        binary = Path(rerun_cli.__file__).parent / "rerun"
        if binary.is_file():
            return str(binary)
    except ImportError:
        pass
    here = Path(sys.executable).parent / "rerun"
    found = str(here) if here.is_file() else shutil.which("rerun")
    if not found:
        raise PipevisionError("the `rerun` command is not installed; pip install rerun-sdk")
    return found


def _rerun(*args: str, timeout_s: float = 600.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [rerun_executable(), *args], capture_output=True, text=True, timeout=timeout_s
    )


_RRD_MAGIC = b"RRF2"  # the first bytes of every rerun recording


def _existing(path: str | Path) -> Path:
    """`path` if it is a rerun recording file; PipevisionError naming what it is otherwise."""
    if Path(path).is_dir():
        raise PipevisionError(f"{path} is a folder: pass a .rrd file written with --rerun")
    if not Path(path).is_file():
        raise PipevisionError(f"{path}: recording not found; pass a .rrd written with --rerun")
    with open(path, "rb") as f:
        head = f.read(len(_RRD_MAGIC))
    if head != _RRD_MAGIC:
        what = "an empty file" if not head else f"a file starting with {head!r}"
        raise PipevisionError(
            f"{path}: not a rerun recording ({what}; a .rrd starts with {_RRD_MAGIC!r}); pass "
            "a .rrd written with --rerun (a bag goes to `pipevision process-bag --rerun`)"
        )
    return Path(path)


def verify_recording(path: str | Path) -> tuple[bool, str]:
    """Run `rerun rrd verify FILE`: (passed, its output).

    Passing needs exit code 0 and the file counted as verified: rerun 0.41 exits 0 with
    "0 files verified" for a file cut before its first message.
    """
    proc = _rerun("rrd", "verify", str(_existing(path)), timeout_s=120)
    text = (proc.stdout + proc.stderr).strip()
    m = re.search(r"(\d+) files? verified without error", text)
    return proc.returncode == 0 and m is not None and int(m.group(1)) >= 1, text


def optimize_recording(path: str | Path) -> None:
    """Compact a saved recording's chunks in place (`rerun rrd optimize`, object-store profile).

    Rows logged one by one arrive in thousands of small chunks, which the web viewer loads
    slowly; compacted, `rerun rrd stats` no longer flags the file. Written to a temporary file
    beside it and renamed over it, so the recording is never left half written.
    """
    src = _existing(path)
    tmp = src.with_name(src.name + ".optimizing.rrd")
    proc = _rerun("rrd", "optimize", str(src), "-o", str(tmp))
    if proc.returncode != 0 or not tmp.is_file():
        tmp.unlink(missing_ok=True)
        raise OutputError(
            f"{src}: `rerun rrd optimize` failed (exit {proc.returncode}): "
            f"{(proc.stderr or proc.stdout).strip()[-400:]}; the recording is kept as written"
        )
    os.replace(tmp, src)


@dataclass(frozen=True)
class ChunkStats:
    """What `rerun rrd stats` says of a recording's chunking."""

    num_chunks: int  # chunks of the recording store
    lower_bound: int  # fewest chunks at the profile's chunk size
    flagged: bool  # rerun suggests `rerun rrd optimize`
    text: str  # the whole output


def chunk_stats(path: str | Path) -> ChunkStats:
    """Run `rerun rrd stats FILE` and read its optimization check."""
    proc = _rerun("rrd", "stats", str(_existing(path)), timeout_s=120)
    text = proc.stdout + proc.stderr

    def number(label: str) -> int:
        m = re.search(label + r":\s*([\d\s]+?) chunks", text)
        return int(re.sub(r"\s", "", m.group(1))) if m else -1

    return ChunkStats(
        number("effective"), number("theoretical lower bound"), "unoptimized" in text, text
    )


def _check_port_free(host: str, port: int, what: str, note: str = "") -> None:
    with socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as the viewer binds
        try:
            s.bind((host, port))
        except OSError as err:
            raise OutputError(
                f"{what} port {port}{note} on {host} is in use ({err.strerror}); pass another "
                f"--port, or stop what holds it (`ss -ltnp 'sport = :{port}'` names it)"
            ) from err


def view_recording(
    path: str | Path,
    web: bool = False,
    port: int | None = None,
    host: str = LOCALHOST,
    grpc_port: int | None = None,
    on_start: Callable[[subprocess.Popen[Any]], None] | None = None,
) -> int:
    """Open a saved .rrd in the rerun viewer (native, or served to a browser with `web`).

    Args:
        path: the recording.
        web: serve a web viewer (http://HOST:PORT) and its gRPC server instead of a window.
        port: web viewer port (default 9090).
        host: the address both servers bind (default 127.0.0.1: this machine only).
            "0.0.0.0" exposes the recording, unauthenticated, to anyone who can reach this
            machine on the network.
        grpc_port: the gRPC server's port (default 9876, or `port` + 1 when `port` is given).
        on_start: called with the viewer's process once started (tests).

    Returns:
        The viewer's exit code; 130 after SIGINT, 143 after SIGTERM (the viewer is stopped).

    Raises:
        OutputError: a port is already in use.
        UsageError: the gRPC port (`port` + 1) is beyond 65535, or a window is asked for where
            there is no display.
    """
    cmd = [rerun_executable(), str(_existing(path))]
    if not web and no_display():
        raise UsageError(
            f"{path}: no screen to open the viewer's window on (DISPLAY and WAYLAND_DISPLAY are "
            f"unset); serve it to a browser instead: pipevision view {path} --web"
        )
    if web:
        port = WEB_PORT if port is None else int(port)
        grpc_port = (
            (GRPC_PORT if port == WEB_PORT else port + 1) if grpc_port is None else grpc_port
        )
        if not 1 <= grpc_port <= 65535:
            raise UsageError(
                f"--port {port}: the gRPC server takes the next port, {grpc_port}, which is "
                "beyond 65535; pass a web viewer port of at most 65534"
            )
        _check_port_free(host, port, "web viewer")
        _check_port_free(host, grpc_port, "gRPC server", " (the web viewer's port + 1)")
        cmd += ["--web-viewer", "--bind", host, "--web-viewer-port", str(port)]
        cmd += ["--port", str(grpc_port)]
        shown = "127.0.0.1" if host == LOCALHOST else socket.gethostname()
        grpc_url = quote(f"rerun+http://{shown}:{grpc_port}/relay", safe="")
        where = "this machine only" if host == LOCALHOST else f"{host}: the network can read it"
        print(f"web viewer ({where}): http://{shown}:{port}/?url={grpc_url}  (Ctrl-C stops it)")
        sys.stdout.flush()
    return run_until_stopped(cmd, on_start)


def no_display() -> bool:
    """True on Linux without an X11 or Wayland display (a server, a container, ssh without -X)."""
    if not sys.platform.startswith("linux"):
        return False
    return not any(os.environ.get(v) for v in ("DISPLAY", "WAYLAND_DISPLAY", "WAYLAND_SOCKET"))


class _Stopped(Exception):
    def __init__(self, signum: int) -> None:
        self.signum = signum


def run_until_stopped(
    cmd: list[str], on_start: Callable[[subprocess.Popen[Any]], None] | None = None
) -> int:
    """Run `cmd` in its own process group until it exits or we get SIGINT/SIGTERM.

    The group is always stopped on return (SIGTERM, then SIGKILL after 5 s).
    """

    def stop(signum: int, _frame: FrameType | None) -> None:
        raise _Stopped(signum)

    handled = (signal.SIGINT, signal.SIGTERM)
    main = threading.current_thread() is threading.main_thread()
    old = {s: signal.signal(s, stop) for s in handled} if main else {}
    proc = subprocess.Popen(cmd, start_new_session=True)
    try:
        if on_start is not None:
            on_start(proc)
        return proc.wait()
    except _Stopped as stopped:
        return 128 + stopped.signum
    except KeyboardInterrupt:
        return 128 + signal.SIGINT
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        stop_group(proc)


def serve_web(
    host: str = LOCALHOST, port: int = WEB_PORT, grpc_port: int = GRPC_PORT, timeout_s: float = 30
) -> tuple[subprocess.Popen[Any], str, str]:
    """Start a rerun web viewer and gRPC server bound to `host`: (process, gRPC URL, page URL).

    The server runs in its own process group; stop it with `stop_group`. It keeps what it is
    sent for viewers that connect later.

    Raises:
        OutputError: a port is in use, or the server did not listen within `timeout_s`.
    """
    _check_port_free(host, port, "web viewer")
    _check_port_free(host, grpc_port, "gRPC server")
    cmd = [rerun_executable(), "--serve-web", "--bind", host, "--web-viewer-port", str(port)]
    proc = subprocess.Popen([*cmd, "--port", str(grpc_port)], start_new_session=True)
    shown = "127.0.0.1" if host in (LOCALHOST, "0.0.0.0", "::") else host
    deadline = time.monotonic() + timeout_s
    while True:
        with socket.socket() as s:
            if s.connect_ex((shown, grpc_port)) == 0:
                break
        if proc.poll() is not None or time.monotonic() > deadline:
            stop_group(proc)
            raise OutputError(
                f"the rerun server on {host}:{grpc_port} did not start (exit {proc.returncode})"
            )
        time.sleep(0.1)
    grpc_url = f"rerun+http://{shown}:{grpc_port}/relay"
    return proc, grpc_url, f"http://{shown}:{port}/?url={quote(grpc_url, safe='')}"


def stop_group(proc: subprocess.Popen[Any]) -> None:
    """Stop a process started with start_new_session and its group: SIGTERM, then SIGKILL."""
    for sig, wait_s in ((signal.SIGTERM, 5.0), (signal.SIGKILL, 5.0)):
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            return  # the group is gone
        try:
            proc.wait(timeout=wait_s)
        except subprocess.TimeoutExpired:
            continue
        if sig == signal.SIGTERM:
            try:  # the leader exited; anything left in its group goes too
                os.killpg(proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        return
