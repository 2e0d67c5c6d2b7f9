"""What a path given as a bag is (io/bags/sniff.py), on real recordings and on impostors."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from pipevision.io.bags.sniff import bag_kind, why_not_a_bag
from pipevision.user_files import link_loop, path_problem

REAL_BAGS = Path(__file__).resolve().parents[2] / "shared" / "data" / "real_bags"


def _real(name: str) -> Path:
    path = REAL_BAGS / name
    if not path.is_file():
        if os.environ.get("CI") == "true":
            pytest.fail(f"{path} is missing")
        pytest.skip(f"{path} is missing")
    return path


@pytest.mark.parametrize("name", ["example.bag", "example-bz2.bag", "example-lz4.bag"])
def test_real_ros1_bags_are_recognised_and_pass(name):
    path = _real(name)
    assert bag_kind(path) == "ros1"
    assert why_not_a_bag(path) is None


def test_a_ros2_folder_written_by_rosbags_passes_and_its_mcap_file_too(tmp_path):
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    folder = tmp_path / "run"
    with Writer(folder, version=8, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection("/x", "std_msgs/msg/String", typestore=store)
        msg = store.types["std_msgs/msg/String"](data="a")
        writer.write(conn, 1, store.serialize_cdr(msg, "std_msgs/msg/String"))
    assert bag_kind(folder) == "ros2-folder" and why_not_a_bag(folder) is None
    mcap = next(folder.glob("*.mcap"))
    assert bag_kind(mcap) == "mcap" and why_not_a_bag(mcap) is None
    named_bag = tmp_path / "run.bag"
    folder.rename(named_bag)
    assert "rename the folder" in (why_not_a_bag(named_bag) or "")


def test_a_real_bag_under_another_name_is_named_for_what_it_is(tmp_path):
    wrong = tmp_path / "cam.mcap"
    wrong.write_bytes(_real("example.bag").read_bytes())
    why = why_not_a_bag(wrong) or ""
    assert "a ROS 1 bag" in why and str(tmp_path / "cam.bag") in why


@pytest.mark.parametrize(
    "data, words",
    [
        (b"\x89PNG\r\n\x1a\n" + bytes(8), "a PNG image, not a bag"),
        (b"\xff\xd8\xff\xe0" + bytes(8), "a JPEG image, not a bag"),
        (b"PK\x03\x04" + bytes(8), "a zip archive, not a bag"),
        (b"hello, world\n", "a text file, not a bag"),
        (bytes(range(200, 216)), "unknown format"),
    ],
)
def test_impostors_are_named(tmp_path, data, words):
    path = tmp_path / "x.bag"
    path.write_bytes(data)
    assert words in (why_not_a_bag(path) or "")


def test_links_and_folders(tmp_path):
    loop = tmp_path / "loop.bag"
    os.symlink("loop.bag", loop)
    dangling = tmp_path / "gone.bag"
    os.symlink("nowhere.bag", dangling)
    (tmp_path / "empty").mkdir()
    (tmp_path / "pics").mkdir()
    (tmp_path / "pics" / "a.png").write_bytes(b"")
    assert link_loop(loop) and not link_loop(dangling) and not link_loop(tmp_path)
    assert bag_kind(loop) == "loop" and bag_kind(dangling) == "dangling"
    assert "nowhere.bag" in (why_not_a_bag(dangling) or "")
    assert "empty folder" in (why_not_a_bag(tmp_path / "empty") or "")
    assert "not a ROS 2 bag" in (why_not_a_bag(tmp_path / "pics") or "")
    assert "not found" in (why_not_a_bag(tmp_path / "none.bag") or "")
    assert path_problem(tmp_path / "empty") == "is a folder, not a file"
    assert path_problem(tmp_path / "pics" / "a.png") is None


def test_a_text_file_is_never_named_by_a_magic_it_happens_to_start_with(tmp_path):
    """ "BM" opens a BMP, "BZh" a bzip2 file, yet "BMW: 1" is YAML: magics name non-text only."""
    from pipevision.errors import ConfigError
    from pipevision.user_files import read_yaml_file

    (tmp_path / "a.yaml").write_text("BMW: 1\nBZh: 2\n")
    assert read_yaml_file(tmp_path / "a.yaml", ConfigError, "config file") == {"BMW": 1, "BZh": 2}
    (tmp_path / "b.yaml").write_bytes(b"BM" + bytes(range(128, 160)))
    with pytest.raises(ConfigError, match="is a BMP image, not a text file"):
        read_yaml_file(tmp_path / "b.yaml", ConfigError, "config file")
