"""Campaigns and bag batches on a real Dask scheduler + workers (subprocesses on loopback).

One scheduler and one worker serve the module; the fault tests add a worker they kill, or a
scheduler of their own. Every process is stopped by its PID. Trials are cheap: truth
perception at 162x120, started over the pipe, with timeouts of 2 s of simulated time.
"""

from __future__ import annotations

import csv
import json
import math
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from dask_procs import LoopbackCluster

from pipevision.cli import main
from pipevision.errors import OutputError
from pipevision.mission.trial import TrialConfig
from pipevision.runs.campaign import run_campaign

N = 4  # trials in a campaign
CHEAP = TrialConfig(
    image_scale=0.125, end_at_grasp=True, survey_timeout_s=2.0, grasp_timeout_s=2.0, abort_s=0.5
)


def _condition():
    from pipevision.mission.conditions import started

    return started("dvl_filtered_compensation", "over_pipe")


def _rows(path: Path) -> list[dict[str, str]]:
    """The CSV's rows without wall_s (the one column that is not a function of the seed)."""
    with path.open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    for r in rows:
        assert float(r.pop("wall_s")) > 0
    return rows


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    cl = LoopbackCluster(tmp_path_factory.mktemp("dask"))
    try:
        cl.add_worker("a")
        yield cl
    finally:
        cl.stop()
    assert all(p.poll() is not None for p in cl.procs.values())


@pytest.fixture(scope="module")
def local_rows(tmp_path_factory):
    """The local pool's CSV (2 spawned processes) for the campaign the tests run."""
    out = run_campaign(tmp_path_factory.mktemp("local"), [_condition()], N, workers=2, config=CHEAP)
    return _rows(out.csv_path)


@pytest.mark.slow
def test_campaign_on_the_scheduler_equals_the_local_pool(cluster, local_rows, tmp_path):
    out = run_campaign(tmp_path, [_condition()], N, config=CHEAP, scheduler=cluster.address)
    rows = _rows(out.csv_path)
    assert rows == local_rows
    assert [int(r["seed"]) for r in rows] == list(range(N))
    assert len({r["ee_error_m"] for r in rows}) == N  # the seeds differ: so do the trials
    doc = json.loads((tmp_path / "manifest.json").read_text())
    assert doc["config"]["scheduler"] == cluster.address and doc["config"]["workers"] is None

    # warm state: the worker built the robot model and the renderer once (the plugin's
    # warm-up), every trial took them from its caches
    from distributed import Client

    def caches():
        from pipevision.mission.loop import _models, _renderer

        return _models.cache_info(), _renderer.cache_info()

    with Client(cluster.address, timeout=10, set_as_default=False) as c:
        info = c.run(caches, workers=[cluster.worker_address("a")])
    ((models, renderer),) = info.values()
    assert models.misses == 1 and renderer.misses == 1
    assert renderer.hits >= N

    # a rerun with the same settings runs nothing: every trial is in the CSV
    seen = []
    again = run_campaign(
        tmp_path, [_condition()], N, config=CHEAP, scheduler=cluster.address,
        progress=lambda i, n, r: seen.append(r),
    )  # fmt: skip
    assert seen == [] and _rows(again.csv_path) == local_rows


@pytest.mark.slow
def test_a_killed_worker_s_trial_runs_elsewhere_and_every_trial_once(cluster, local_rows, tmp_path):
    cluster.add_worker("victim")
    victim = cluster.worker_address("victim")
    from distributed import Client

    outcome: dict = {}

    def campaign():
        try:
            outcome["out"] = run_campaign(
                tmp_path, [_condition()], N, config=CHEAP, scheduler=cluster.address
            )
        except BaseException as err:  # noqa: BLE001 - handed to the test thread
            outcome["error"] = err

    thread = threading.Thread(target=campaign)
    thread.start()
    killed_with: list = []
    with Client(cluster.address, timeout=10, set_as_default=False) as c:
        deadline = time.monotonic() + 60
        while not killed_with and time.monotonic() < deadline and thread.is_alive():
            busy = c.processing(workers=[victim]).get(victim, [])
            if busy:
                time.sleep(0.5)  # into the trial
                killed_with = list(c.processing(workers=[victim]).get(victim, []))
                cluster.kill("victim")
            time.sleep(0.05)
    thread.join(120)
    assert not thread.is_alive()
    assert killed_with, "the victim never got a trial"
    assert "error" not in outcome, outcome.get("error")
    rows = _rows(outcome["out"].csv_path)
    assert rows == local_rows  # every trial exactly once, the same results
    assert cluster.procs["victim"].returncode == -9


def _truths(bag: Path) -> dict[int, dict]:
    from pipevision.io.bags.writer import truth_path

    lines = truth_path(bag).read_text().splitlines()
    return {d["stamp_ns"]: d for d in map(json.loads, lines)}


@pytest.mark.slow
def test_process_bag_of_two_bags_through_the_scheduler(cluster, tmp_path, capsys):
    from pipevision.sim.render.render_source import make_sample_bag

    bags = [
        make_sample_bag(tmp_path / f"b{i}.bag", 4, fmt="ros1", scale=0.125, seed=i) for i in (1, 2)
    ]
    out = tmp_path / "out"
    argv = ["process-bag", *map(str, bags), "--out", str(out), "--no-progress",
            "--scheduler", cluster.address]  # fmt: skip
    assert main(argv) == 0
    printed = capsys.readouterr().out
    detected = 0
    for bag in bags:
        assert f"{bag}: 4 pairs (4 new, 0 resumed)" in printed
        truth = _truths(bag)
        rows = [json.loads(x) for x in (out / f"{bag.stem}.jsonl").read_text().splitlines()]
        assert sorted(r["stamp_ns"] for r in rows) == sorted(truth)
        for r in rows:
            if r["detected"]:
                detected += 1
                d, t = np.array(r["axis_dir"]), np.array(truth[r["stamp_ns"]]["axis_dir"])
                assert math.degrees(math.acos(min(1.0, abs(d @ t)))) < 10
        assert json.loads((out / f"{bag.stem}.summary.json").read_text())["complete"]
        assert (out / f"{bag.stem}_poses.bag").is_file()
    assert detected >= 4
    manifest = json.loads((out / "manifest.json").read_text())
    assert {"b1", "b2"} <= set(json.dumps(manifest).replace('"', " ").split())


@pytest.mark.slow
def test_scheduler_gone_is_a_clear_error_and_the_finished_trials_are_kept(tmp_path):
    cl = LoopbackCluster(tmp_path / "logs")
    try:
        cl.add_worker("w")
        outcome: dict = {}

        def campaign():
            try:
                run_campaign(tmp_path / "c", [_condition()], N, config=CHEAP, scheduler=cl.address)
            except BaseException as err:  # noqa: BLE001 - handed to the test thread
                outcome["error"] = err

        thread = threading.Thread(target=campaign)
        thread.start()
        csv_path = tmp_path / "c" / "campaign.csv"
        deadline = time.monotonic() + 90
        while time.monotonic() < deadline and thread.is_alive():
            if csv_path.is_file() and len(csv_path.read_text().splitlines()) >= 2:
                break  # the header and a first trial
            time.sleep(0.05)
        cl.kill("scheduler")
        thread.join(60)
        assert not thread.is_alive()
    finally:
        cl.stop()
    err = outcome.get("error")
    assert isinstance(err, OutputError), err
    assert "lost the connection to the Dask scheduler" in str(err) and "rerun" in str(err)
    kept = _rows(csv_path)
    assert 1 <= len(kept) < N
    # the rerun (locally now) resumes: only the trials not kept run
    seen = []
    out = run_campaign(
        tmp_path / "c", [_condition()], N, workers=1, config=CHEAP,
        progress=lambda i, n, r: seen.append(r.seed),
    )  # fmt: skip
    assert sorted(seen) == sorted(set(range(N)) - {int(r["seed"]) for r in kept})
    assert [int(r["seed"]) for r in _rows(out.csv_path)] == list(range(N))


def test_no_scheduler_at_the_address_is_a_clear_error_before_anything_is_written(tmp_path):
    from dask_procs import free_port

    address = f"tcp://127.0.0.1:{free_port()}"
    with pytest.raises(OutputError, match=f"no Dask scheduler answers at {address}"):
        run_campaign(tmp_path / "c", [_condition()], 1, config=CHEAP, scheduler=address)
    assert not (tmp_path / "c").exists()


@pytest.mark.parametrize(
    ("address", "ok"),
    [
        ("tcp://127.0.0.1:8786", True),
        ("tcp://node-07.cluster.lab:8786", True),
        ("tcp://[::1]:8786", True),
        ("tcp://127.0.0.1:0", False),
        ("tcp://127.0.0.1:65536", False),
        ("tcp://127.0.0.1", False),
        ("127.0.0.1:8786", False),
        ("tls://127.0.0.1:8786", False),
        ("tcp://:8786", False),
    ],
)
def test_scheduler_addresses(address, ok):
    from pipevision.errors import ConfigError
    from pipevision.runs.cluster import check_address

    if ok:
        assert check_address(address) == address
    else:
        with pytest.raises(ConfigError, match="tcp://HOST:PORT"):
            check_address(address)


def test_workers_with_another_pipevision_are_refused_by_name():
    from types import SimpleNamespace

    from pipevision.errors import ConfigError
    from pipevision.runs.cluster import _check_workers, worker_info

    mine = worker_info()
    answers = {
        "tcp://10.0.0.6:40000": mine,
        "tcp://10.0.0.7:40000": {**mine, "version": "0.0.1"},
        "tcp://10.0.0.8:40000": ModuleNotFoundError("No module named 'pipevision'"),
    }
    client = SimpleNamespace(
        wait_for_workers=lambda n, timeout: None, run=lambda fn, on_error: answers
    )
    with pytest.raises(ConfigError) as err:
        _check_workers(client, "tcp://10.0.0.5:8786", 1.0)
    text = str(err.value)
    assert "tcp://10.0.0.7:40000: 0.0.1" in text and "10.0.0.8:40000: cannot run pipevision" in text
    assert "10.0.0.6" not in text and f"pipevision {mine['version']}" in text
    client.run = lambda fn, on_error: {"tcp://10.0.0.6:40000": mine}
    _check_workers(client, "tcp://10.0.0.5:8786", 1.0)  # the same version: accepted

    def no_worker(n, timeout):
        raise TimeoutError

    client.wait_for_workers = no_worker
    with pytest.raises(OutputError, match="no worker after 1 s; start workers with `dask worker"):
        _check_workers(client, "tcp://10.0.0.5:8786", 1.0)
