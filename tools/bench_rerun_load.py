"""How long the web viewer takes to load recordings, in a real (headless) browser.

    PYTHONPATH=. python tools/bench_rerun_load.py REFERENCE.rrd CANDIDATE.rrd [--shots DIR]

Each recording is served with `pipevision view --web` (127.0.0.1, free ports) and opened in
headless Chromium (software WebGL, tests/cdp_pipe.py). The load time is from navigation to
the last byte of the viewer's gRPC stream (`ReadMessages`): the viewer reads the stream as it
ingests it, so the stream ends when the recording is in. Printed per file: size, `rerun rrd
stats` chunks (and whether rerun flags the file), bytes streamed, load time, and its RATIO to
the first file's, timed in the same run. A screenshot of each viewer after loading goes to
--shots.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import cv2  # noqa: E402

from pipevision.io.rerun_view import chunk_stats  # noqa: E402
from tests.cdp_pipe import Chromium  # noqa: E402
from tests.test_rerun_view import free_port_pair, start_view, wait_listening  # noqa: E402

QUIET_S = 8.0  # no stream bytes for this long: loaded
TIMEOUT_S = 300.0


def load_time(path: Path, shot: Path) -> tuple[float, int]:
    """(seconds to the gRPC stream's last byte, bytes streamed) of one recording."""
    port = free_port_pair()
    view = start_view(path, port)
    try:
        wait_listening(port)
        wait_listening(port + 1)
        with Chromium(1600, 1000) as browser:
            grpc = f"rerun%2Bhttp%3A%2F%2F127.0.0.1%3A{port + 1}%2Fproxy"
            browser.open(f"http://127.0.0.1:{port}/?url={grpc}")
            t0 = None
            streams: set[str] = set()
            last, total = 0.0, 0  # browser clock of the last stream byte; bytes streamed
            seen = start = time.monotonic()  # our clock when stream bytes last arrived
            while time.monotonic() - start < TIMEOUT_S:
                browser.drain(0.5)
                for e in browser.events:
                    method, p = e.get("method"), e.get("params", {})
                    if method == "Network.requestWillBeSent":
                        t0 = p["timestamp"] if t0 is None else t0
                        if "ReadMessages" in p["request"]["url"]:
                            streams.add(p["requestId"])
                    elif method == "Network.dataReceived" and p["requestId"] in streams:
                        last, seen = max(last, p["timestamp"]), time.monotonic()
                        total += int(p.get("encodedDataLength") or p.get("dataLength") or 0)
                browser.events.clear()
                if total and time.monotonic() - seen > QUIET_S:
                    break
            took = (last - t0) if t0 is not None and last else float("nan")
            print(f"  {path}: stream ended {took:.1f} s after navigation, {total} B", flush=True)
            try:
                cv2.imwrite(str(shot), browser.screenshot(timeout_s=300)[:, :, ::-1])
            except TimeoutError:
                print(f"  {path}: no screenshot within 300 s", flush=True)
            return took, total
    finally:
        os.kill(view.pid, signal.SIGTERM)
        view.wait(timeout=30)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("files", nargs="+", type=Path, help="recordings; the first is the reference")
    ap.add_argument("--shots", type=Path, default=Path("out/bench_rerun_load"))
    args = ap.parse_args()
    args.shots.mkdir(parents=True, exist_ok=True)
    print(f"{'recording':40s} {'MB':>6s} {'chunks':>7s} {'bound':>6s} {'flagged':>7s} "
          f"{'streamed MB':>11s} {'load s':>7s} {'ratio':>6s}")  # fmt: skip
    ref = None
    for i, f in enumerate(args.files):
        st = chunk_stats(f)
        t, total = load_time(f, args.shots / f"viewer_{i}.png")
        ref = t if ref is None else ref
        print(f"{str(f)[-40:]:40s} {f.stat().st_size / 1e6:6.1f} {st.num_chunks:7d} "
              f"{st.lower_bound:6d} {str(st.flagged):>7s} {total / 1e6:11.1f} {t:7.1f} "
              f"{t / ref:6.2f}", flush=True)  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
