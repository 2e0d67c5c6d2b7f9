"""A real browser opens `pipevision view --web`: true image colours, a 3D scene, drawn series.

Headless Chromium (Debian's `chromium`, software WebGL through SwiftShader) loads the web
viewer of a short recording over the DevTools protocol, waits until the panels have drawn,
and checks the screenshot: the left camera panel shows the logged image's colours where no
mask is drawn (no tint), the 3D panel holds coloured entities, the time-series panel has
lines across it. The screenshot is kept in `out/test-artifacts/rerun_viewer.png`
(`PIPEVISION_ARTIFACTS` overrides the folder). A missing Chromium fails in CI (CI=true) and
wherever apt-get could install it (present, and run as root as `make setup` does); it is
skipped only where apt is unavailable.
"""

from __future__ import annotations

import os
import shutil
import signal
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from tests.cdp_pipe import Chromium, chromium_executable
from tests.rerun_recording import write_short_recording
from tests.test_rerun_view import free_port_pair, start_view, wait_listening

ARTIFACTS = Path(
    os.environ.get("PIPEVISION_ARTIFACTS", Path(__file__).parents[1] / "out/test-artifacts")
)
WIDTH, HEIGHT = 1600, 1000
LOAD_TIMEOUT_S = 300.0  # software WebGL on a busy 2-core machine draws a frame in 10-50 s


def chromium_missing_verdict(env: dict[str, str], apt_usable: bool) -> str:
    """What a missing Chromium means: "fail" in CI or where apt could install it, else "skip"."""
    if env.get("CI", "").lower() == "true" or apt_usable:
        return "fail"
    return "skip"


def apt_usable() -> bool:
    """apt-get is here and we may run it as `make setup` does (root, no sudo)."""
    return shutil.which("apt-get") is not None and os.geteuid() == 0


def _need_chromium() -> None:
    if chromium_executable() is not None:
        return
    if chromium_missing_verdict(dict(os.environ), apt_usable()) == "fail":
        pytest.fail("chromium is missing: `make setup` installs it (apt-get install -y chromium)")
    pytest.skip("chromium is not installed and apt-get is not usable here: install Chromium")


def test_a_missing_chromium_is_skipped_only_without_apt_and_outside_ci():
    assert chromium_missing_verdict({}, False) == "skip"
    assert chromium_missing_verdict({}, True) == "fail"
    assert chromium_missing_verdict({"CI": "true"}, False) == "fail"
    assert chromium_missing_verdict({"CI": "TRUE"}, False) == "fail"
    assert chromium_missing_verdict({"CI": "false"}, False) == "skip"


def _saturated(rgb: np.ndarray) -> np.ndarray:
    hsv = cv2.cvtColor(np.ascontiguousarray(rgb[:, :, ::-1]), cv2.COLOR_BGR2HSV)
    return (hsv[..., 1] > 90) & (hsv[..., 2] > 80)


def _panels(shot: np.ndarray) -> dict[str, np.ndarray]:
    """The default layout's panels: cameras on the left half, 3D over the series on the right."""
    h, w = shot.shape[:2]
    top, bottom, mid = int(0.07 * h), int(0.93 * h), h // 2
    return {
        "left camera": shot[top:mid, : w // 2],
        "right camera": shot[mid + 30 : bottom, : w // 2],
        "3D": shot[top:mid, w // 2 + 10 :],
        "series": shot[mid + 30 : bottom, w // 2 + 60 :],
    }


def _image_box(panel: np.ndarray) -> tuple[int, int, int, int] | None:
    """(x0, y0, x1, y1) of the image drawn in a camera panel (its non-white block)."""
    ink = panel.astype(int).sum(axis=2) < 690
    rows, cols = ink.sum(axis=1), ink.sum(axis=0)
    if rows.max() < 0.2 * panel.shape[1]:
        return None
    ys = np.flatnonzero(rows > 0.6 * rows.max())
    xs = np.flatnonzero(cols > 0.6 * cols.max())
    return int(xs[0]), int(ys[0]), int(xs[-1]) + 1, int(ys[-1]) + 1


def _drawn(shot: np.ndarray) -> bool:
    """Both images, coloured 3D entities and series lines across the plot are on screen."""
    p = _panels(shot)
    images = all(_image_box(p[k]) is not None for k in ("left camera", "right camera"))
    series_cols = _saturated(p["series"]).any(axis=0).mean()
    return images and _saturated(p["3D"]).sum() > 300 and series_cols > 0.5


def _loaded(shot: np.ndarray, previous: np.ndarray | None) -> bool:
    """Drawn, and the same as the screenshot before (nothing is still arriving or decoding)."""
    if previous is None or previous.shape != shot.shape or not _drawn(shot):
        return False
    return float(np.abs(shot.astype(float) - previous).mean()) < 0.5


def _camera_colour_error(shot: np.ndarray, rec) -> tuple[float, np.ndarray]:
    """(median |screen - logged| [levels], mean colour offset (3,)) off the masks and legend."""
    panel = _panels(shot)["left camera"]
    box = _image_box(panel)
    assert box is not None, "no image in the left camera panel"
    x0, y0, x1, y1 = box
    screen = panel[y0:y1, x0:x1].astype(float)
    size = (x1 - x0, y1 - y0)
    logged = cv2.resize(rec.left_rgb, size, interpolation=cv2.INTER_AREA).astype(float)
    masked = cv2.resize(rec.left_masks.astype(np.uint8), size, interpolation=cv2.INTER_NEAREST)
    clean = cv2.dilate(masked, np.ones((9, 9), np.uint8)) == 0
    clean[: int(0.4 * size[1]), : int(0.4 * size[0])] = False  # the legend
    clean &= logged.sum(axis=2) > 30  # not the black border of the undistorted image
    assert clean.mean() > 0.2, "too little of the image is free of overlays to compare"
    diff = np.abs(screen - logged)[clean]
    return float(np.median(diff)), (screen[clean] - logged[clean]).mean(axis=0)


@pytest.mark.slow
def test_web_viewer_in_a_real_browser(tmp_path):
    _need_chromium()
    rec = write_short_recording(tmp_path / "short.rrd", n=4)
    port = free_port_pair()
    view = start_view(rec.path, port)
    shot = previous = None
    try:
        wait_listening(port)
        wait_listening(port + 1)
        with Chromium(WIDTH, HEIGHT) as browser:
            grpc = f"rerun%2Bhttp%3A%2F%2F127.0.0.1%3A{port + 1}%2Frelay"
            browser.open(f"http://127.0.0.1:{port}/?url={grpc}")
            deadline = time.monotonic() + LOAD_TIMEOUT_S
            previous = None
            while time.monotonic() < deadline:
                time.sleep(3.0)
                previous, shot = shot, browser.screenshot()
                if _loaded(shot, previous):
                    break
    finally:
        os.kill(view.pid, signal.SIGTERM)
        view.wait(timeout=30)
    assert shot is not None
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(ARTIFACTS / "rerun_viewer.png"), shot[:, :, ::-1])
    assert _loaded(shot, previous), (
        f"the viewer had not drawn after {LOAD_TIMEOUT_S} s; see {ARTIFACTS}"
    )
    median, offset = _camera_colour_error(shot, rec)
    assert median < 12, f"camera panel differs from the logged image by {median} levels"
    assert np.abs(offset).max() < 10, f"camera panel is tinted by {offset} (RGB)"
