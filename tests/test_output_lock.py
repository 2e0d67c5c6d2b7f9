"""One writer per output folder: a second run is refused with the holder's name, a dead one's lock
is taken over, and a killed holder (SIGKILL: no clean-up at all) leaves no lock behind."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from pipevision.errors import OutputError
from pipevision.output_lock import LOCK_NAME, lock_holder, output_lock

HOLD = """
import sys, time
from pipevision.output_lock import output_lock
with output_lock(sys.argv[1], "process-bag"):
    print("held", flush=True)
    time.sleep(60)
"""


def test_a_second_writer_is_refused_and_named(tmp_path):
    with output_lock(tmp_path / "out", "process-bag") as folder:
        assert folder == tmp_path / "out"
        held = lock_holder(folder)
        assert held is not None and held["pid"] == os.getpid()
        assert held["command"] == "process-bag"
        with pytest.raises(OutputError, match=r"being written by `pipevision process-bag` \(pid"):
            with output_lock(folder, "sim campaign"):
                pass
    assert lock_holder(tmp_path / "out") is None  # released: empty
    with output_lock(tmp_path / "out", "sim campaign"):  # and free again
        assert lock_holder(tmp_path / "out")["command"] == "sim campaign"  # type: ignore[index]


def test_another_process_is_refused_until_it_is_killed(tmp_path):
    out = tmp_path / "out"
    holder = subprocess.Popen([sys.executable, "-c", HOLD, str(out)], stdout=subprocess.PIPE,
                              text=True)  # fmt: skip
    try:
        assert holder.stdout is not None and holder.stdout.readline().strip() == "held"
        with pytest.raises(OutputError, match=f"pid {holder.pid} on"):
            with output_lock(out, "process-bag"):
                pass
    finally:
        holder.send_signal(signal.SIGKILL)
        holder.wait(10)
    assert lock_holder(out)["pid"] == holder.pid  # type: ignore[index]  # left as it was
    with output_lock(out, "process-bag"):  # the kernel released the dead holder's flock
        assert lock_holder(out)["pid"] == os.getpid()  # type: ignore[index]


def test_a_stale_lock_file_is_taken_over_with_a_word(tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    done = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True)  # fmt: skip
    stale = {"command": "process-bag", "pid": int(done.stdout), "host": "h", "since_utc": "t"}
    (out / LOCK_NAME).write_text(json.dumps(stale))
    t0 = time.perf_counter()
    with output_lock(out, "process-bag"):
        pass
    assert time.perf_counter() - t0 < 1.0  # no waiting on a stale lock
    err = capsys.readouterr().err
    assert f"taking over the lock left by `pipevision process-bag` (pid {stale['pid']}" in err


def test_an_unwritable_place_is_an_output_error(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(OutputError, match="cannot create the output lock"):
        with output_lock(blocker / "out", "process-bag"):
            pass


@pytest.fixture(scope="module")
def small_bag(tmp_path_factory):
    from pipevision.sim.render.render_source import make_sample_bag

    return make_sample_bag(tmp_path_factory.mktemp("bag") / "run.bag", 2, fmt="ros1", scale=0.1)


def test_process_bag_into_a_folder_another_run_writes_is_refused(small_bag, tmp_path, capsys):
    from pipevision.cli import main
    from pipevision.errors import EXIT_IO

    out = tmp_path / "out"
    with output_lock(out, "sim campaign"):
        code = main(["process-bag", str(small_bag), "--out", str(out), "--no-progress"])
    assert code == EXIT_IO
    err = capsys.readouterr().err
    assert "being written by `pipevision sim campaign`" in err
    assert not (out / "run.jsonl").exists()
    assert main(["process-bag", str(small_bag), "--out", str(out), "--no-progress"]) == 0


def test_a_refused_batch_leaves_no_empty_folder(small_bag, tmp_path, capsys):
    from pipevision.cli import main

    out = tmp_path / "new"
    missing = tmp_path / "missing.bag"
    assert main(["process-bag", str(small_bag), str(missing), "--out", str(out)]) != 0
    assert "missing.bag" in capsys.readouterr().err
    assert not out.exists()


def test_a_folder_belongs_to_one_command(small_bag, tmp_path, capsys):
    """process-bag into a campaign's folder, and a campaign into process-bag's, are refused
    before anything is written (the other's manifest.json was overwritten before)."""
    from pipevision.cli import main
    from pipevision.errors import EXIT_USAGE, ProvenanceError
    from pipevision.provenance import MANIFEST_NAME, read_manifest, write_manifest
    from pipevision.runs.campaign import run_campaign

    camp = tmp_path / "campaign"
    camp.mkdir()
    write_manifest(camp, {"kind": "sim-campaign"})
    assert main(["process-bag", str(small_bag), "--out", str(camp), "--no-progress"]) == EXIT_USAGE
    assert "holds the outputs of another command ('sim-campaign'" in capsys.readouterr().err
    assert read_manifest(camp) == {"manifest_version": 1, "kind": "sim-campaign"}
    bags = tmp_path / "bags"
    assert main(["process-bag", str(small_bag), "--out", str(bags), "--no-progress"]) == 0
    before = (bags / MANIFEST_NAME).read_text()
    with pytest.raises(ProvenanceError, match="`pipevision sim campaign` writes only into"):
        run_campaign(bags, n=1, workers=1)
    assert (bags / MANIFEST_NAME).read_text() == before
    assert not (bags / "campaign.csv").exists()
