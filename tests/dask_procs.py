"""A Dask scheduler and workers as subprocesses on loopback, stopped by PID (tests only)."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class LoopbackCluster:
    """`dask scheduler` on 127.0.0.1 and `dask worker`s (--nthreads 1, no nanny, no dashboard)."""

    def __init__(self, log_dir: Path, startup_s: float = 60.0) -> None:
        self.log_dir = Path(log_dir)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.port = free_port()
        self.address = f"tcp://127.0.0.1:{self.port}"
        self.startup_s = startup_s
        self.procs: dict[str, subprocess.Popen] = {}
        self.scheduler = self._start(
            "scheduler",
            ["distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port", str(self.port),
             "--no-dashboard", "--no-show"],
        )  # fmt: skip
        deadline = time.monotonic() + startup_s
        while True:  # the scheduler listens
            try:
                socket.create_connection(("127.0.0.1", self.port), timeout=1).close()
                break
            except OSError as err:
                if self.scheduler.poll() is not None or time.monotonic() > deadline:
                    self.stop()
                    raise RuntimeError(f"scheduler did not start: {self.log('scheduler')}") from err
                time.sleep(0.1)

    def _start(self, name: str, args: list[str]) -> subprocess.Popen:
        log = (self.log_dir / f"{name}.log").open("w")
        proc = subprocess.Popen(
            [sys.executable, "-m", *args], stdout=log, stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL, env=os.environ.copy(),
        )  # fmt: skip
        self.procs[name] = proc
        return proc

    def log(self, name: str) -> str:
        return (self.log_dir / f"{name}.log").read_text()[-3000:]

    def add_worker(self, name: str) -> subprocess.Popen:
        """Start a worker named `name` and wait until the scheduler lists it."""
        proc = self._start(
            name,
            ["distributed.cli.dask_worker", self.address, "--nthreads", "1", "--no-nanny",
             "--no-dashboard", "--name", name, "--death-timeout", "60",
             "--local-directory", str(self.log_dir / name)],
        )  # fmt: skip
        deadline = time.monotonic() + self.startup_s
        while self.worker_address(name) is None:
            if proc.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(f"worker {name} did not start: {self.log(name)}")
            time.sleep(0.2)
        return proc

    def workers(self) -> dict[str, str]:
        """{worker name: address} as the scheduler lists them."""
        from distributed import Client

        with Client(self.address, timeout=10, set_as_default=False) as c:
            info = c.scheduler_info(n_workers=-1)["workers"]
        return {str(w["name"]): a for a, w in info.items()}

    def worker_address(self, name: str) -> str | None:
        return self.workers().get(name)

    def kill(self, name: str) -> None:
        """SIGKILL the process `name` (by its PID) and reap it."""
        proc = self.procs[name]
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(10)

    def stop(self) -> None:
        """Stop every process started here, by PID: SIGTERM, then SIGKILL after 10 s.

        The workers first, so that they do not log the scheduler's going away.
        """
        procs = [p for n, p in self.procs.items() if n != "scheduler"] + [self.scheduler]
        for proc in procs:
            if proc.poll() is None:
                os.kill(proc.pid, signal.SIGTERM)
        for proc in procs:
            try:
                proc.wait(10)
            except subprocess.TimeoutExpired:
                os.kill(proc.pid, signal.SIGKILL)
                proc.wait(10)
