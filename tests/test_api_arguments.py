"""The library's objects refuse a wrong argument where it is given, not deep inside (#188-#210).

`PipelineConfig(frames=5)` or `radius_m=50`, `Pipeline(None, cfg)`, `pipe.process([L, R])`,
`StereoFrame(..., stamp_ns=-1 or 1.5)`: a pipevision error naming the argument and the fix.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pipevision.calib_files import load_stereo
from pipevision.errors import ArgumentError, ConfigError
from pipevision.vision.config_file import pipeline_config_from_dict
from pipevision.vision.frame import StereoFrame
from pipevision.vision.image.detect2d import Detect2DConfig
from pipevision.vision.pipeline import Pipeline
from pipevision.vision.pipeline_config import PipelineConfig
from pipevision.vision.pose.pipe_frame import PipeFrameConfig

SIM = Path(__file__).resolve().parent.parent / "calib" / "sim"


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"frames": 5}, r"PipelineConfig\.frames must be a PipeFrameConfig .*got the int 5"),
        ({"detect2d": {"roi": 1}}, r"PipelineConfig\.detect2d must be a Detect2DConfig"),
        ({"pose_tracker": None}, r"PipelineConfig\.pose_tracker must be a TrackerConfig"),
        ({"radius_m": 50}, r"radius_m 50 m is beyond any pipe's.*is radius_m in metres \(0\.05"),
    ],
)
def test_pipeline_config_refuses_wrong_settings_when_built(kwargs, match) -> None:
    with pytest.raises(ConfigError, match=match):
        PipelineConfig(**kwargs)


def test_nested_settings_are_checked_at_every_level() -> None:
    bad = Detect2DConfig(roi=3)  # type: ignore[arg-type]  (Detect2DConfig does not check it)
    with pytest.raises(ConfigError, match=r"PipelineConfig\.detect2d\.roi must be a"):
        PipelineConfig(detect2d=bad)
    ok = PipelineConfig(frames=PipeFrameConfig(), radius_m=2.0)
    assert ok.radius_m == 2.0 and pipeline_config_from_dict({"radius_m": 0.06}).radius_m == 0.06
    with pytest.raises(ConfigError, match="top level: PipelineConfig.radius_m 50 m"):
        pipeline_config_from_dict({"radius_m": 50})  # from a file: the key path first


def test_pipeline_refuses_what_is_no_rig_or_config() -> None:
    rig = load_stereo(SIM)
    with pytest.raises(ArgumentError, match=r"rig must be a StereoRig \(load_stereo\(DIR\)\)"):
        Pipeline(None, PipelineConfig())  # type: ignore[arg-type]
    with pytest.raises(ArgumentError, match=r"cfg must be a PipelineConfig .*got str"):
        Pipeline(rig, "cfg", robot=False)  # type: ignore[arg-type]
    pipe = Pipeline(rig, PipelineConfig(), robot=False)
    img = np.zeros((rig.left.height, rig.left.width, 3), np.uint8)
    with pytest.raises(ArgumentError, match="process takes a StereoFrame .*got list"):
        pipe.process([img, img])  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("stamp", "match"),
    [
        (-1, r"in \[0, 2\^63 - 1\] ns"),
        (2**63, r"in \[0, 2\^63 - 1\] ns"),
        (1.5, "a whole number of ns, got 1.5"),
        (float("nan"), "a whole number of ns"),
        ("5", "got the str '5'"),
        (True, "got the bool"),
    ],
)
def test_stereo_frame_refuses_a_stamp_the_wire_cannot_carry(stamp, match) -> None:
    img = np.zeros((4, 4, 3), np.uint8)
    with pytest.raises(ArgumentError, match=match):
        StereoFrame(img, img, stamp_ns=stamp)


def test_stereo_frame_takes_whole_stamps_of_any_number_type() -> None:
    img = np.zeros((4, 4, 3), np.uint8)
    for stamp in (0, np.int64(7), 3.0, 2**63 - 1):
        assert StereoFrame(img, img, stamp_ns=stamp).stamp_ns == int(stamp)  # type: ignore[arg-type]
        assert type(StereoFrame(img, img, stamp_ns=stamp).stamp_ns) is int  # type: ignore[arg-type]
