"""How long the web viewer takes to load recordings, in a real (headless) browser.

    PYTHONPATH=. python tools/bench_rerun_load.py REFERENCE.rrd CANDIDATE.rrd [--shots DIR]

Each recording is served with `pipevision view --web` (127.0.0.1, free ports) and opened in
headless Chromium (software WebGL, tests/cdp_pipe.py). Loaded: from navigation to a complete,
still screen (two screenshots in a row the same, data on screen); software WebGL makes a
screenshot take seconds, so this is coarse (one screenshot's time) and an upper bound. Printed
per file: size, `rerun rrd stats` chunks against rerun's lower bound (and whether rerun flags
the file), the bytes of the viewer's gRPC stream and when its last byte arrived, the load time
and its RATIO to the first file's, timed in the same run (nan: not within TIMEOUT_S, counted
as TIMEOUT_S for the ratio), and the CPU seconds that Chromium's processes and the viewer's
server spent from navigation to loaded (on a shared machine the wall time mostly measures the
other jobs; the CPU time does not: on an idle 2-core machine the load takes about CPU s / 2 or
more, never less than the stream's time). The 1-minute load average at the start is printed.
The last screenshot of each goes to --shots.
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
import numpy as np  # noqa: E402

from pipevision.io.rerun.view import chunk_stats  # noqa: E402
from tests.cdp_pipe import Chromium  # noqa: E402
from tests.test_rerun_view import free_port_pair, start_view, wait_listening  # noqa: E402

TIMEOUT_S = 420.0
TICKS = os.sysconf("SC_CLK_TCK")


def cpu_seconds(pids: list[int]) -> float:
    """User + system CPU seconds of these processes and all their descendants (alive now).

    Read from /proc (Linux, as the Chromium this runs): field 4 of /proc/PID/stat is the parent,
    14 and 15 the user and system clock ticks.
    """
    stats: dict[int, tuple[int, float]] = {}
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            fields = (d / "stat").read_text().rsplit(")", 1)[1].split()
        except OSError:  # gone meanwhile
            continue
        stats[int(d.name)] = (int(fields[1]), (int(fields[11]) + int(fields[12])) / TICKS)
    children: dict[int, list[int]] = {}
    for pid, (ppid, _) in stats.items():
        children.setdefault(ppid, []).append(pid)
    total, todo, seen = 0.0, list(pids), set()
    while todo:
        pid = todo.pop()
        if pid in seen or pid not in stats:
            continue
        seen.add(pid)
        total += stats[pid][1]
        todo += children.get(pid, [])
    return total


def load_time(path: Path, shot: Path) -> tuple[float, float, int, float]:
    """(s to a complete, still screen; s to the stream's last byte; bytes streamed; CPU s).

    Complete and still: two screenshots in a row that are the same (mean difference < 0.5
    levels) and show data (the camera panel is not blank). Its time is when the first of the
    two was asked for; nan when that did not happen within TIMEOUT_S.
    """
    port = free_port_pair()
    view = start_view(path, port)
    try:
        wait_listening(port)
        wait_listening(port + 1)
        with Chromium(1600, 1000) as browser:
            grpc = f"rerun%2Bhttp%3A%2F%2F127.0.0.1%3A{port + 1}%2Fproxy"
            pids = [browser.proc.pid, view.pid]
            cpu0 = cpu_seconds(pids)
            start = time.monotonic()
            browser.open(f"http://127.0.0.1:{port}/?url={grpc}")
            t0, streams, last, total = None, set(), 0.0, 0
            previous, asked_before, loaded = None, 0.0, float("nan")
            cpu = float("nan")
            img = np.zeros((1000, 1600, 3), np.uint8)
            while time.monotonic() - start < TIMEOUT_S:
                asked = time.monotonic() - start
                try:
                    img = browser.screenshot(timeout_s=max(1.0, TIMEOUT_S - asked))
                except TimeoutError:
                    break
                except RuntimeError as err:  # the page is still being set up (or crashed)
                    print(f"  {path}: {err} at {asked:.0f} s", flush=True)
                    time.sleep(3.0)
                    continue
                for e in browser.events:
                    method, p = e.get("method"), e.get("params", {})
                    if method == "Network.requestWillBeSent":
                        t0 = p["timestamp"] if t0 is None else t0
                        if "ReadMessages" in p["request"]["url"]:
                            streams.add(p["requestId"])
                    elif method == "Network.dataReceived" and p["requestId"] in streams:
                        last = max(last, p["timestamp"])
                        total += int(p.get("encodedDataLength") or p.get("dataLength") or 0)
                browser.events.clear()
                shows_data = img[80:480, :530].std() > 5.0
                if previous is not None and shows_data:
                    if np.abs(img.astype(float) - previous).mean() < 0.5:
                        loaded = asked_before
                        cpu = cpu_seconds(pids) - cpu0  # includes the last two screenshots
                        break
                previous, asked_before = img.astype(float), asked
                time.sleep(2.0)
            cv2.imwrite(str(shot), img[:, :, ::-1])
            streamed = (last - t0) if t0 is not None and last else float("nan")
            return loaded, streamed, total, cpu
    finally:
        os.kill(view.pid, signal.SIGTERM)
        view.wait(timeout=30)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("files", nargs="+", type=Path, help="recordings; the first is the reference")
    ap.add_argument("--shots", type=Path, default=Path("out/bench_rerun_load"))
    args = ap.parse_args()
    args.shots.mkdir(parents=True, exist_ok=True)
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    print(f"{'recording':32s} {'MB':>6s} {'chunks':>7s} {'bound':>6s} {'flagged':>7s} "
          f"{'streamed MB':>11s} {'stream s':>8s} {'loaded s':>8s} {'ratio':>6s} "
          f"{'CPU s':>6s}")  # fmt: skip
    ref = None
    for i, f in enumerate(args.files):
        st = chunk_stats(f)
        t, streamed, total, cpu = load_time(f, args.shots / f"viewer_{i}.png")
        ref = (t if t == t else TIMEOUT_S) if ref is None else ref  # nan: not within the timeout
        print(f"{str(f)[-32:]:32s} {f.stat().st_size / 1e6:6.1f} {st.num_chunks:7d} "
              f"{st.lower_bound:6d} {str(st.flagged):>7s} {total / 1e6:11.1f} {streamed:8.1f} "
              f"{t:8.1f} {t / ref:6.2f} {cpu:6.1f}", flush=True)  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
