"""Wrong files and paths given where a file is expected, and out-of-range sizes and ports.

Part of the table of wrong inputs (`cli_cases.CASES` includes these): a PNG or a binary file as
a settings file, a folder or a symbolic-link loop where a file goes, every kind of thing that is
not a bag given to process-bag and stream, calibrations that are a file, have three cameras or
disagree with themselves, an image scale of 7, a web port whose gRPC port is beyond 65535, a
recording into /proc. `make_wrong_files` builds the fixtures under {wrong}.
"""

from __future__ import annotations

import gzip
import os
import shutil
import zipfile
from pathlib import Path

from cli_case import Case

C = Case
PAIR = "--calib {pair}/calib {pair}/left.png {pair}/right.png"
IMAGES = "{pair}/left.png {pair}/right.png"
PB = "--out {tmp}/out --no-progress"
REAL_BAG = Path(__file__).resolve().parents[2] / "shared" / "data" / "real_bags" / "example.bag"

_CONFIG_FILES = (
    ("binary", "binary.yaml", ("binary.yaml", "not a text file")),
    ("a PNG image", "image.png", ("image.png", "PNG image", "not a text file")),
    ("a JPEG image", "photo.jpg", ("photo.jpg", "JPEG image")),
    ("a folder", "folder", ("folder", "is a folder")),
    ("a dangling link", "dangling.yaml", ("dangling.yaml", "does not exist")),
    ("a file with NUL bytes", "nul.yaml", ("nul.yaml", "NUL bytes")),
    ("a ROS 1 bag", "ros1.bag", ("ros1.bag", "ROS 1 bag", "not a text file")),
    ("a zip archive", "archive.zip", ("archive.zip", "zip archive")),
)
_NOT_BAGS = (
    ("a PNG named .bag", "png.bag", ("png.bag", "PNG image, not a bag")),
    ("a PNG named .mcap", "png.mcap", ("png.mcap", "PNG image, not a bag")),
    ("a text file named .bag", "text.bag", ("text.bag", "text file, not a bag")),
    ("a zip named .bag", "zip.bag", ("zip.bag", "zip archive, not a bag")),
    ("a gzipped bag", "gz.bag", ("gz.bag", "gzip file", "not a bag")),
    ("a ROS 1 bag named .mcap", "ros1.mcap", ("ros1.mcap", "ROS 1 bag", "rename it to")),
    ("a ROS 1 bag named .db3", "ros1.db3", ("ros1.db3", "ROS 1 bag", "ros1.bag")),
    ("a ROS 2 folder named .bag", "ros2.bag", ("ros2.bag", "named like a ROS 1 bag", "rename")),
    ("an mcap file named .bag", "mcap.bag", ("mcap.bag", ".mcap file", "rename it to")),
    ("an SQLite file named .bag", "sqlite.bag", ("sqlite.bag", ".db3 file", "rename it to")),
    ("an empty folder", "folder", ("folder", "empty folder, not a bag")),
    ("a folder of images", "images", ("images", "without metadata.yaml", "not a ROS 2 bag")),
    ("a symbolic-link loop", "loop.bag", ("loop.bag", "leads back to itself")),
    ("a dangling link", "dangling.bag", ("dangling.bag", "does not exist")),
)
_CALIBS = (
    ("a PNG file", "image.png", ("image.png", "is a file, not a calibration folder")),
    ("a symbolic-link loop", "loop.yaml", ("loop.yaml", "leads back to itself")),
    ("a dangling link", "dangling.yaml", ("dangling.yaml", "does not exist")),
    ("a camchain of 3 cameras", "three.yaml", ("three.yaml", "3 cameras", "cam2")),
    ("ROS and Kalibr files that disagree", "disagree", ("different rigs", "focal length")),
    ("left.yaml a PNG", "png_left", ("left.yaml", "PNG image")),
    ("left.yaml binary", "binary_left", ("left.yaml", "not a text file")),
    ("camchain.yaml a PNG", "png_kalibr", ("camchain.yaml", "PNG image")),
    ("camchain.yaml with NUL bytes", "nul_kalibr", ("camchain.yaml", "NUL bytes")),
)


def _config_cases() -> tuple[Case, ...]:
    cases = [
        C(f"settings file is {what}", f"detect {PAIR} --config {{wrong}}/{name}", 2, words)
        for what, name, words in _CONFIG_FILES
    ]
    cases += [
        C(f"config --check of {what}", f"config --check {{wrong}}/{name}", 2, words)
        for what, name, words in _CONFIG_FILES[:5]
    ]
    cases += [
        C(
            f"stream settings file is {what}",
            f"stream render --n 1 --config {{wrong}}/{name}",
            2,
            words,
        )
        for what, name, words in _CONFIG_FILES[:3]
    ]
    return tuple(cases)


def _bag_cases() -> tuple[Case, ...]:
    cases = [
        C(f"bag is {what}", f"process-bag {{wrong}}/{name} {PB}", 3, words)
        for what, name, words in _NOT_BAGS
    ]
    cases += [
        C(
            f"stream of {what}",
            f"stream {{wrong}}/{name} --calib {{pair}}/calib --start-delay 0",
            3,
            words,
        )
        for what, name, words in _NOT_BAGS
        if name.endswith(".bag") and name != "loop.bag" and name != "dangling.bag"
    ]
    return tuple(cases)


def _calib_cases() -> tuple[Case, ...]:
    cases = [
        C(f"calibration is {what}", f"detect --calib {{wrong}}/{name} {IMAGES}", 3, words)
        for what, name, words in _CALIBS
    ]
    cases += [
        C(
            f"render calibration is {what}",
            f"render --calib {{wrong}}/{name} --out {{tmp}}/r",
            3,
            words,
        )
        for what, name, words in _CALIBS[:4]
    ]
    cases.append(
        C(
            "calibration given as its camchain.yaml",
            f"detect --calib {{wrong}}/camchain.yaml {IMAGES} --json",
            0,
            ('"detected"',),
        )
    )
    return tuple(cases)


FILE_CASES: tuple[Case, ...] = (
    *_config_cases(),
    *_bag_cases(),
    *_calib_cases(),
    # sizes and ports beyond what works
    C("stream: image scale 7", "stream render --scale 7 --n 1", 2, ("--scale", "0.05-2", "7")),
    C("stream: image scale NaN", "stream render --scale nan --n 1", 2, ("--scale", "0.05-2")),
    C("demo: image scale 7", "demo --scale 7 --no-record", 2, ("--scale", "0.05-2")),
    C("trial: image scale 0.001", "sim trial --scale 0.001", 2, ("--scale", "0.05-2")),
    C("campaign: image scale 3", "sim campaign --scale 3 --out {tmp}/c", 2, ("--scale", "0.05-2")),
    C("control: image scale 100", "control --scale 100", 2, ("--scale", "0.05-2")),
    C("plant: image scale 9", "sim plant --scale 9", 2, ("--scale", "0.05-2")),
    C(
        "view: web port 65535 (gRPC beyond)",
        "view x.rrd --web --port 65535",
        2,
        ("--port", "1-65534", "next port"),
    ),  # fmt: skip
    # recordings where none can be written: refused before the work
    C(
        "rerun into /proc",
        f"detect {PAIR} --rerun /proc/x.rrd",
        4,
        ("--rerun", "kernel file system"),
    ),  # fmt: skip
    C(
        "rerun into a folder below /proc",
        f"detect {PAIR} --rerun /proc/a/b/x.rrd",
        4,
        ("--rerun", "kernel file system"),
    ),  # fmt: skip
    C(
        "rerun onto an existing folder",
        f"detect {PAIR} --rerun {{wrong}}/folder.rrd",
        4,
        ("--rerun", "it is a folder"),
    ),  # fmt: skip
)


def make_wrong_files(root: Path, pair: Path) -> Path:
    """Build {wrong}: every wrong file the cases above name, beside the fixtures' `pair`."""
    import cv2
    import numpy as np
    import yaml

    from pipevision.calib_files import load_stereo, save_kalibr

    wrong = root / "wrong"
    wrong.mkdir()
    png = cv2.imencode(".png", np.zeros((4, 4, 3), np.uint8))[1].tobytes()
    jpg = cv2.imencode(".jpg", np.zeros((8, 8, 3), np.uint8))[1].tobytes()
    ros1 = REAL_BAG.read_bytes() if REAL_BAG.is_file() else b"#ROSBAG V2.0\n" + bytes(64)
    (wrong / "binary.yaml").write_bytes(bytes(range(128, 256)))
    (wrong / "image.png").write_bytes(png)
    (wrong / "photo.jpg").write_bytes(jpg)
    (wrong / "folder").mkdir()
    (wrong / "folder.rrd").mkdir()
    (wrong / "empty.rrd").write_bytes(b"RRF2")  # only the magic: enough to be taken for one
    (wrong / "nul.yaml").write_bytes(b"radius_m: 0.05\n\x00\x00\n")
    (wrong / "ros1.bag").write_bytes(ros1)
    with zipfile.ZipFile(wrong / "archive.zip", "w") as z:
        z.writestr("settings.yaml", "radius_m: 0.05\n")
    for name in ("loop.yaml", "loop.bag"):
        os.symlink(name, wrong / name)
    for name in ("dangling.yaml", "dangling.bag"):
        os.symlink("nowhere", wrong / name)
    (wrong / "png.bag").write_bytes(png)
    (wrong / "png.mcap").write_bytes(png)
    (wrong / "text.bag").write_text("these are my notes, not a recording\n")
    shutil.copy(wrong / "archive.zip", wrong / "zip.bag")
    (wrong / "gz.bag").write_bytes(gzip.compress(ros1))
    (wrong / "ros1.mcap").write_bytes(ros1)
    (wrong / "ros1.db3").write_bytes(ros1)
    (wrong / "ros2.bag").mkdir()
    (wrong / "ros2.bag" / "metadata.yaml").write_text("rosbag2_bagfile_information: {}\n")
    (wrong / "mcap.bag").write_bytes(b"\x89MCAP0\r\n" + bytes(64))
    (wrong / "sqlite.bag").write_bytes(b"SQLite format 3\x00" + bytes(84))
    (wrong / "images").mkdir()
    shutil.copy(pair / "left.png", wrong / "images" / "left.png")
    rig = load_stereo(pair / "calib")
    save_kalibr(rig, wrong / "camchain.yaml")
    doc = yaml.safe_load((wrong / "camchain.yaml").read_text())
    yaml.safe_dump({**doc, "cam2": doc["cam1"]}, (wrong / "three.yaml").open("w"))
    shutil.copytree(pair / "calib", wrong / "disagree")
    doc["cam0"]["intrinsics"][0] *= 1.02
    yaml.safe_dump(doc, (wrong / "disagree" / "camchain.yaml").open("w"))
    for name, left in (("png_left", png), ("binary_left", bytes(range(128, 256)))):
        shutil.copytree(pair / "calib", wrong / name)
        (wrong / name / "left.yaml").write_bytes(left)
    for name, data in (("png_kalibr", png), ("nul_kalibr", b"cam0:\x00\n")):
        (wrong / name).mkdir()
        (wrong / name / "camchain.yaml").write_bytes(data)
    return wrong
