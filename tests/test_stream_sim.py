"""`pipevision stream sim:EP`: the rig rebuilt for the plant's frames, and the size check."""

from __future__ import annotations

import numpy as np
import pytest

from pipevision.errors import ConfigError
from pipevision.mission.loop import _renderer
from pipevision.runs.sim_frames import check_sim_frame, sim_rig
from pipevision.runs.stream_run import open_source
from pipevision.sim.render.files import DEFAULT_CALIB
from pipevision.vision.frame import StereoFrame


@pytest.mark.parametrize("scale", [0.125, 0.25, 0.5])
def test_sim_rig_is_the_rig_the_plant_renders_with(scale: float) -> None:
    out = _renderer(str(DEFAULT_CALIB), scale, "clear", 48, False).out_rig  # the plant's
    rig = sim_rig(scale)
    for mine, plant in ((rig.left, out.left), (rig.right, out.right)):
        assert (mine.width, mine.height) == (plant.width, plant.height)
        np.testing.assert_allclose(mine.K, plant.K, atol=1e-12)
    np.testing.assert_allclose(rig.T_right_left, out.T_right_left, atol=1e-12)
    # the sizes the docs give for these scales of the 1292x964 rig
    sizes = {0.125: (162, 120), 0.25: (323, 241), 0.5: (646, 482)}
    assert (rig.left.width, rig.left.height) == sizes[scale]


def test_a_frame_of_another_scale_is_refused_with_the_fix() -> None:
    rig = sim_rig(0.5)
    small = np.zeros((120, 162, 3), np.uint8)
    frame = StereoFrame(small, small, 0, source="sim:tcp://127.0.0.1:6000")
    with pytest.raises(ConfigError, match=r"renders 162x120 images.*--scale 0.5.*646x482"):
        check_sim_frame(frame, rig, 0.5)
    check_sim_frame(StereoFrame(small, small, 0), sim_rig(0.125), 0.125)  # the right one passes


@pytest.mark.parametrize("spec", ["sim:", "sim:http://x:1", "sim:tcp://127.0.0.1:*"])
def test_a_sim_source_needs_an_endpoint_to_connect_to(spec: str) -> None:
    with pytest.raises(ConfigError, match="sim:"):
        open_source(spec)


def test_a_stream_that_got_no_frame_fails_and_says_why(monkeypatch, capsys):
    import pipevision.runs.stream_run as stream_run
    from pipevision.cli import main
    from pipevision.errors import EXIT_FAILED_RUN

    none = stream_run.StreamStats(0, 0, 0, float("nan"), float("nan"), 0.0)
    monkeypatch.setattr(stream_run, "stream_source", lambda job, say: none)
    assert main(["stream", "sim:tcp://127.0.0.1:6999", "--endpoint", "tcp://127.0.0.1:*"]) == (
        EXIT_FAILED_RUN
    )
    out = capsys.readouterr().out
    assert "0 frames: the source gave none" in out and "nan" not in out


def test_a_malformed_frame_message_does_not_end_the_stream(tmp_path) -> None:
    """#140: a poll whose only message was dropped is not the idle timeout."""
    import threading
    import time

    from pipevision.io.stream.frames import FRAME_TOPIC, SimSource, publish_frame
    from pipevision.io.stream.messages import MessagePublisher

    pub = MessagePublisher(f"ipc://{tmp_path}/frames.ipc", FRAME_TOPIC)
    img = np.full((4, 6, 3), 7, np.uint8)
    stop = threading.Event()

    def send() -> None:
        t0 = time.monotonic()
        while not stop.is_set() and time.monotonic() - t0 < 0.6:  # the bad ones first
            pub.publish({"stamp_ns": 1, "shape": [4, 6, 3]}, topic=FRAME_TOPIC)  # no image bytes
            time.sleep(0.02)
        while not stop.is_set():
            publish_frame(pub, StereoFrame(img, img, 5), render_ns=0)
            time.sleep(0.02)

    thread = threading.Thread(target=send, daemon=True)
    with SimSource(pub.endpoint, idle_timeout_s=3.0, first_timeout_s=3.0, n=1) as source:
        thread.start()
        try:
            frames = list(source)
        finally:
            stop.set()
            thread.join()
        assert source._sub.drops.total >= 1
    pub.close()
    assert len(frames) == 1 and frames[0].stamp_ns == 5
