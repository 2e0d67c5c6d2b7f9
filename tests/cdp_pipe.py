"""A headless Chromium driven over the Chrome DevTools protocol on a pipe (no websocket).

`--remote-debugging-pipe` makes Chromium read protocol messages from fd 3 and write replies
to fd 4, each a JSON object followed by a NUL byte. Only what the viewer test needs: open a
page, take screenshots, read network events. The browser runs in its own process group and
is stopped by its PID (`close`, or the context manager).
"""

from __future__ import annotations

import base64
import json
import os
import shutil
import signal
import subprocess
import tempfile
import time
from typing import Any

import numpy as np

CHROMIUM_FLAGS = (
    "--headless=new",
    "--no-sandbox",  # root in a container
    "--use-gl=angle",
    "--use-angle=swiftshader",  # software WebGL
    "--enable-unsafe-swiftshader",
    "--ignore-gpu-blocklist",
    "--no-first-run",
    "--no-default-browser-check",
    "--disable-extensions",
    "--mute-audio",
    "--hide-scrollbars",
)


def chromium_executable() -> str | None:
    """The Chromium binary on PATH (Debian's `chromium`), or None."""
    for name in ("chromium", "chromium-browser", "google-chrome"):
        if found := shutil.which(name):
            return found
    return None


class Chromium:
    """One headless Chromium with one page (`open`), driven over the DevTools pipe."""

    def __init__(self, width: int = 1600, height: int = 1000) -> None:
        exe = chromium_executable()
        if exe is None:
            raise FileNotFoundError("chromium is not installed (apt-get install -y chromium)")
        self.width, self.height = width, height
        self._profile = tempfile.mkdtemp(prefix="pipevision_chromium_")
        to_child_r, self._to_child = os.pipe()
        self._from_child, from_child_w = os.pipe()
        cmd = [
            exe,
            *CHROMIUM_FLAGS,
            "--remote-debugging-pipe",
            f"--user-data-dir={self._profile}",
            f"--window-size={width},{height}",
            "about:blank",
        ]

        def wire() -> None:  # the child's fd 3 reads our commands, its fd 4 writes replies
            import fcntl

            r, w = (fcntl.fcntl(fd, fcntl.F_DUPFD, 10) for fd in (to_child_r, from_child_w))
            os.dup2(r, 3)
            os.dup2(w, 4)

        self.proc = subprocess.Popen(
            cmd,
            pass_fds=(3, 4),  # kept open after `wire` put the pipes there
            preexec_fn=wire,
            start_new_session=True,
            stdout=subprocess.DEVNULL,
            stderr=open(os.environ.get("CDP_LOG", os.devnull), "w"),
        )
        os.close(to_child_r)
        os.close(from_child_w)
        self._buf = b""
        self._id = 0
        self.events: list[dict[str, Any]] = []
        self.session: str | None = None

    def _send(self, method: str, params: dict | None = None, session: bool = True) -> int:
        self._id += 1
        msg: dict[str, Any] = {"id": self._id, "method": method, "params": params or {}}
        if session and self.session is not None:
            msg["sessionId"] = self.session
        os.write(self._to_child, json.dumps(msg).encode() + b"\0")
        return self._id

    def _read(self, timeout_s: float) -> dict[str, Any]:
        import select

        deadline = time.monotonic() + timeout_s
        while b"\0" not in self._buf:
            left = deadline - time.monotonic()
            if left <= 0 or not select.select([self._from_child], [], [], left)[0]:
                raise TimeoutError(f"no DevTools message in {timeout_s} s")
            chunk = os.read(self._from_child, 1 << 20)
            if not chunk:
                raise ConnectionError("chromium closed the DevTools pipe")
            self._buf += chunk
        raw, _, self._buf = self._buf.partition(b"\0")
        return json.loads(raw)

    def call(
        self, method: str, params: dict | None = None, timeout_s: float = 60, session: bool = True
    ) -> dict:
        """Send a command and return its result (events met meanwhile go to `events`)."""
        i = self._send(method, params, session)
        deadline = time.monotonic() + timeout_s
        while True:
            msg = self._read(max(0.1, deadline - time.monotonic()))
            if msg.get("id") == i:
                if "error" in msg:
                    raise RuntimeError(f"{method}: {msg['error']}")
                return msg.get("result", {})
            self.events.append(msg)

    def open(self, url: str) -> None:
        """Open `url` in a new page and attach to it."""
        target = self.call("Target.createTarget", {"url": "about:blank"}, session=False)
        attached = self.call(
            "Target.attachToTarget",
            {"targetId": target["targetId"], "flatten": True},
            session=False,
        )
        self.session = attached["sessionId"]
        self.call("Network.enable")
        self.call("Page.enable")
        size = {"width": self.width, "height": self.height, "deviceScaleFactor": 1}
        self.call("Emulation.setDeviceMetricsOverride", {**size, "mobile": False})
        self.call("Page.navigate", {"url": url})

    def drain(self, timeout_s: float = 0.05) -> None:
        """Collect pending events into `events`."""
        try:
            while True:
                self.events.append(self._read(timeout_s))
        except TimeoutError:
            pass

    def screenshot(self, timeout_s: float = 120) -> np.ndarray:
        """(H, W, 3) uint8 RGB screenshot of the page."""
        import cv2

        data = self.call("Page.captureScreenshot", {"format": "png"}, timeout_s=timeout_s)["data"]
        bgr = cv2.imdecode(np.frombuffer(base64.b64decode(data), np.uint8), cv2.IMREAD_COLOR)
        return bgr[:, :, ::-1].copy()

    def close(self) -> None:
        """Stop the browser's process group (by its PID) and remove its profile."""
        for fd in (self._to_child, self._from_child):
            try:
                os.close(fd)
            except OSError:
                pass
        try:
            os.killpg(self.proc.pid, signal.SIGTERM)
            self.proc.wait(timeout=10)
        except ProcessLookupError:
            pass
        except subprocess.TimeoutExpired:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait(timeout=10)
        shutil.rmtree(self._profile, ignore_errors=True)

    def __enter__(self) -> Chromium:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
