"""Experiment campaigns: N seeded trials per condition in worker processes, CSV, table, plot.

Trial i of every condition uses seed `seed + i`, so conditions are compared on the same pools
(start pose, pipe pose, current and noise streams) wherever their start kind allows it; with
several control `schemes` (`pipevision.mission.schemes`) every scheme runs the same seeds.
"""

from __future__ import annotations

import csv
import time
from collections.abc import Callable, Generator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, fields
from multiprocessing import get_context
from pathlib import Path
from typing import Any

from pipevision.errors import ConfigError
from pipevision.mission.conditions import CONDITIONS, MissionCondition, get_condition
from pipevision.mission.schemes import check_scheme
from pipevision.mission.trial import TrialConfig, TrialResult
from pipevision.output_lock import output_lock
from pipevision.provenance import check_owner
from pipevision.runs.campaign_table import plot_campaign, read_csv, summary_table, write_csv


@dataclass(frozen=True)
class CampaignOutput:
    """Where a campaign's results went, and its summary table."""

    results: tuple[TrialResult, ...]
    csv_path: Path
    table_path: Path
    plot_path: Path
    table: str  # Markdown summary table
    wall_s: float


def _run_one(condition: str | MissionCondition, config: TrialConfig) -> TrialResult:
    """Worker entry point: one trial (imports inside: spawned processes start empty)."""
    from pipevision.mission.loop import closed_loop

    return closed_loop(condition, config)


def _manifest_record(
    config: TrialConfig,
    conds: list[str],
    schemes: list[str],
    n: int,
    seed: int,
    workers: int | None,
    scheduler: str | None,
    wall: float | None,
) -> dict[str, Any]:
    """The campaign's record: the trials' config, conditions and seeds, the rig's hash."""
    from pipevision.provenance import calibration_record, make_record
    from pipevision.sim.render.files import DEFAULT_CALIB

    settings = {
        "trial": config,
        "conditions": conds,
        "schemes": schemes,
        "n": n,
        "seed": seed,
        "workers": workers,
        "scheduler": scheduler,
    }
    wall_s = None if wall is None else round(wall, 1)
    return make_record(
        "sim-campaign", settings, calibration_record(DEFAULT_CALIB), [], wall_s=wall_s
    )


#: Settings that do not change a trial's result: a campaign may resume with other values.
_RUN_SETTINGS = ("workers", "scheduler")
_Key = tuple[str, str, int]  # (condition, scheme, seed) of a trial


def _key(r: TrialResult) -> _Key:
    return (r.condition, r.scheme, r.seed)


def _finished_rows(out: Path, record: dict[str, Any], resume: bool) -> dict[_Key, TrialResult]:
    """The trials already in OUT/campaign.csv that this campaign may keep (resume).

    A row cut off by an interruption (no line end) is dropped. The CSV is rewritten with the
    rows kept, so that new rows are appended to whole lines.

    Raises:
        ProvenanceError: the rows there were made with other settings (or without a manifest).
    """
    from pipevision.errors import ProvenanceError
    from pipevision.provenance import read_manifest, record_changes

    path = out / "campaign.csv"
    if not resume or not path.is_file():
        path.unlink(missing_ok=True)
        return {}
    text = path.read_text()
    if "\n" in text and not text.endswith("\n"):
        text = text[: text.rindex("\n") + 1]  # the last row was cut off
    fix = "pass --no-resume to start afresh, or another --out"
    old = read_manifest(out)
    if old is None or old.get("kind") != "sim-campaign":
        raise ProvenanceError(
            f"{path} was not written by a campaign with a manifest.json beside it: it cannot "
            f"be resumed; {fix}"
        )
    changes = record_changes(old, record, ignore_config=_RUN_SETTINGS)
    if changes:
        raise ProvenanceError(
            f"{out} holds a campaign made with other settings: {'; '.join(changes)}; rerun "
            f"with its settings to resume it, {fix}"
        )
    path.write_text(text)
    try:
        rows = read_csv(path)
    except (KeyError, TypeError, ValueError) as err:
        raise ProvenanceError(f"{path}: unreadable rows ({err!r}); {fix}") from err
    return {_key(r): r for r in rows}


def _append(path: Path, result: TrialResult) -> None:
    """Append one row to the campaign CSV (with its header when new), on disk at once."""
    import os

    names = [f.name for f in fields(TrialResult)]
    new = not path.is_file() or path.stat().st_size == 0
    with path.open("a", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=names)
        if new:
            w.writeheader()
        w.writerow(result.to_row())
        fh.flush()
        os.fsync(fh.fileno())


def _warm(conditions: Sequence[MissionCondition], config: TrialConfig) -> None:
    """Fill a worker's caches: robot model, a renderer per water, the numba kernels.

    A few steps of a trial per condition render a pair and run TPIK once (`Trial` takes the
    robot model and renderer from the per-process caches of `pipevision.mission.loop`).
    """
    from pipevision.mission.loop import Trial

    for cond in {c.water: c for c in conditions}.values():
        trial = Trial(cond, config)
        for _ in range(round(config.vision_period_s / config.arm_period_s) + 1):
            trial.step()


def _local_results(
    jobs: Sequence[tuple[MissionCondition, TrialConfig]], workers: int
) -> Generator[TrialResult, None, None]:
    """The jobs' results as they finish: in this process (1 worker) or a spawned pool."""
    if workers <= 1 or len(jobs) <= 1:
        for c, cfg in jobs:
            yield _run_one(c, cfg)
        return
    pool = ProcessPoolExecutor(min(workers, len(jobs)), mp_context=get_context("spawn"))
    try:
        futures = [pool.submit(_run_one, c, cfg) for c, cfg in jobs]
        for f in as_completed(futures):
            yield f.result()
    finally:  # an interruption: drop the trials not started, keep the rows written
        pool.shutdown(wait=True, cancel_futures=True)


def _cluster_results(
    jobs: Sequence[tuple[MissionCondition, TrialConfig]],
    scheduler: str,
    conds: Sequence[MissionCondition],
    config: TrialConfig,
) -> Generator[TrialResult, None, None]:
    """The jobs' results as they finish on the Dask cluster at `scheduler` (one task each)."""
    from pipevision.runs.cluster import connect, run_tasks

    with connect(scheduler, _warm, (list(conds), config)) as client:
        for _, result in run_tasks(client, _run_one, jobs, name="trial"):
            yield result


def run_campaign(
    out_dir: str | Path,
    conditions: Sequence[str | MissionCondition] = tuple(CONDITIONS),
    n: int = 20,
    seed: int = 0,
    workers: int = 2,
    config: TrialConfig | None = None,
    progress: Callable[[int, int, TrialResult], None] | None = None,
    schemes: Sequence[str] | None = None,
    *,
    scheduler: str | None = None,
    resume: bool = True,
    show_progress: bool = False,
) -> CampaignOutput:
    """Run `n` trials per condition and scheme on `workers` processes; write campaign.csv/.md/.png.

    `conditions`: names of `CONDITIONS` or `MissionCondition`s (e.g. a variant started over the
    pipe). `schemes` (names of `pipevision.mission.schemes.SCHEMES`): each runs the same seeds;
    None: the scheme of `config` (icat by default).

    `scheduler` (tcp://HOST:PORT): run the trials on that Dask cluster, one task per trial
    (`pipevision.runs.cluster`), instead of `workers` local processes. Either way each finished
    trial's row is appended to campaign.csv as it arrives; a rerun into the same folder with
    the same settings (`resume`) runs only the trials not in it (other settings:
    ProvenanceError; `resume=False` starts afresh). At the end the CSV is rewritten sorted by
    condition, scheme and seed: the same file whatever ran the trials. `show_progress`: a tqdm
    bar with the trials done, the successes and the time left.

    Also writes manifest.json (`pipevision.provenance`): the TrialConfig, conditions, schemes, n,
    seed, workers, scheduler and the hash of the rendered rig's calibration (calib/sim).
    """
    if n < 1 or workers < 1 or seed < 0:
        raise ConfigError(
            f"a campaign needs n >= 1 trials per condition, workers >= 1 and seed >= 0; "
            f"got n={n}, workers={workers}, seed={seed}"
        )
    if scheduler is not None:
        from pipevision.runs.cluster import probe

        scheduler = probe(scheduler)  # before anything is written
    by_name = {get_condition(c).name: get_condition(c) for c in conditions}
    conds = list(by_name)
    if not conds:
        raise ConfigError("a campaign needs at least one condition")
    base = config if config is not None else TrialConfig()
    out = Path(out_dir)
    with output_lock(out, "sim campaign"):  # one writer per folder (docs/io.md)
        schs = [check_scheme(s) for s in (schemes if schemes is not None else (base.scheme,))]
        jobs = [
            (by_name[c], TrialConfig(**{**base.__dict__, "seed": seed + i, "scheme": s}))
            for i in range(n)
            for c in conds
            for s in schs
        ]
        run_workers = None if scheduler else workers

        def record(wall: float | None) -> dict[str, Any]:
            return _manifest_record(base, conds, schs, n, seed, run_workers, scheduler, wall)

        check_owner(out, "sim-campaign", "sim campaign")
        done = _finished_rows(out, record(None), resume)
        from pipevision.provenance import write_manifest

        write_manifest(out, record(None))  # before the first row: an interrupted run can resume
        todo = [(c, cfg) for c, cfg in jobs if (c.name, cfg.scheme, cfg.seed) not in done]
        csv_path, table_path, plot_path = (out / f"campaign.{e}" for e in ("csv", "md", "png"))
        results = list(done.values())
        t0 = time.perf_counter()
        from tqdm import tqdm

        bar = tqdm(
            total=len(jobs), initial=len(results), unit="trial", disable=not show_progress,
            desc="campaign", postfix={"successes": sum(r.success for r in results)},
        )  # fmt: skip
        gen = (
            _cluster_results(todo, scheduler, list(by_name.values()), base)
            if scheduler and todo
            else _local_results(todo, workers)
        )
        try:
            for result in gen:
                _append(csv_path, result)
                results.append(result)
                bar.set_postfix(successes=sum(r.success for r in results), refresh=False)
                bar.update(1)
                if progress:
                    progress(len(results), len(jobs), result)
        finally:
            gen.close()
            bar.close()
        wall = time.perf_counter() - t0
        results.sort(key=lambda r: (conds.index(r.condition), schs.index(r.scheme), r.seed))
        tmp = csv_path.with_name(".campaign.csv.tmp")
        write_csv(results, tmp)
        tmp.replace(csv_path)
        table = summary_table(results, conds, schs)
        table_path.write_text(table)
        plot_campaign(results, conds, plot_path, schemes=schs)
        write_manifest(out, record(wall))
        return CampaignOutput(tuple(results), csv_path, table_path, plot_path, table, wall)
