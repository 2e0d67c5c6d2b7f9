"""`pipevision view --web`: binds 127.0.0.1 unless asked, stops its server on SIGINT/SIGTERM,
names a port that is in use; saved recordings are compacted so `rerun rrd stats` is content."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from pipevision.errors import OutputError
from pipevision.io.rerun.view import chunk_stats, verify_recording, view_recording
from tests.rerun_recording import write_short_recording


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    return write_short_recording(tmp_path_factory.mktemp("view") / "short.rrd", n=3)


def free_port_pair() -> int:
    """A port P with P and P + 1 free on 127.0.0.1 (the web viewer and its gRPC server)."""
    for _ in range(50):
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            port = s.getsockname()[1]
        if port < 65535:
            with socket.socket() as s:
                try:
                    s.bind(("127.0.0.1", port + 1))
                except OSError:
                    continue
            return port
    raise RuntimeError("no two consecutive free ports")


def listeners(port: int) -> set[str]:
    """Addresses with a TCP socket listening on `port` (from /proc/net/tcp, IPv4)."""
    out = set()
    for line in Path("/proc/net/tcp").read_text().splitlines()[1:]:
        local, state = line.split()[1], line.split()[3]
        ip_hex, port_hex = local.split(":")
        if state == "0A" and int(port_hex, 16) == port:
            out.add(socket.inet_ntoa(bytes.fromhex(ip_hex)[::-1]))
    return out


def start_view(path: Path, port: int, *extra: str) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "pipevision.cli", "view", "--web", "--port", str(port)]
    return subprocess.Popen([*cmd, *extra, str(path)], start_new_session=True)


def wait_listening(port: int, timeout_s: float = 60.0) -> set[str]:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if found := listeners(port):
            return found
        time.sleep(0.2)
    raise TimeoutError(f"nothing listens on {port} after {timeout_s} s")


def rerun_processes_of(path: Path) -> list[int]:
    """PIDs whose command line names `path` (the viewer started for it)."""
    pids = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                if str(path).encode() in (d / "cmdline").read_bytes():
                    pids.append(int(d.name))
            except OSError:
                continue
    return pids


def test_saved_recording_is_compacted_and_not_flagged(recording):
    ok, text = verify_recording(recording.path)
    assert ok, text
    stats = chunk_stats(recording.path)
    assert stats.num_chunks > 0 and stats.lower_bound > 0, stats.text[-800:]
    assert not stats.flagged, stats.text[-800:]
    # near rerun's lower bound (as logged, row by row, this recording has ~3x as many chunks)
    assert stats.num_chunks <= 1.5 * stats.lower_bound, stats.text[-800:]


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_view_binds_localhost_and_stops_its_server(recording, sig):
    port = free_port_pair()
    proc = start_view(recording.path, port)
    try:
        assert wait_listening(port) == {"127.0.0.1"}
        assert wait_listening(port + 1) == {"127.0.0.1"}  # the gRPC server
        assert rerun_processes_of(recording.path), "no viewer process"
        os.kill(proc.pid, sig)
        assert proc.wait(timeout=30) == 128 + sig
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=10)
    deadline = time.monotonic() + 10
    while (listeners(port) or listeners(port + 1)) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not listeners(port) and not listeners(port + 1), "the server still holds the ports"
    assert not rerun_processes_of(recording.path), "the viewer outlived `pipevision view`"


def test_view_host_exposes_it(recording):
    port = free_port_pair()
    proc = start_view(recording.path, port, "--host", "0.0.0.0")
    try:
        assert wait_listening(port) == {"0.0.0.0"}
    finally:
        os.kill(proc.pid, signal.SIGTERM)
        proc.wait(timeout=30)


def test_a_port_in_use_is_named(recording):
    port = free_port_pair()
    for busy, name in ((port, "web viewer"), (port + 1, "gRPC server")):
        with socket.socket() as s:
            s.bind(("127.0.0.1", busy))
            s.listen()
            with pytest.raises(OutputError, match=f"{name} port {busy}.* on 127.0.0.1 is in use"):
                view_recording(recording.path, web=True, port=port)
    assert not rerun_processes_of(recording.path)


def test_logger_web_target_serves_on_localhost_until_closed(recording, monkeypatch):
    import functools

    import numpy as np

    import pipevision.io.rerun.log as rerun_log
    from pipevision.io.rerun.view import serve_web

    port = free_port_pair()
    monkeypatch.setattr(
        rerun_log, "serve_web", functools.partial(serve_web, port=port, grpc_port=port + 1)
    )
    log = rerun_log.RerunLogger("web", rig=recording.rig)
    try:
        assert log.url is not None and log.url.startswith(f"http://127.0.0.1:{port}/?url=rerun")
        assert wait_listening(port) == {"127.0.0.1"} and wait_listening(port + 1) == {"127.0.0.1"}
        log.log_scalars("x", 1.0, stamp_ns=0)
        log.log_pose("world/thing", np.eye(4), 0)
    finally:
        log.close()
    assert not listeners(port) and not listeners(port + 1)
