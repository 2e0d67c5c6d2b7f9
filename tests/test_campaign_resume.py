"""A campaign writes each trial's row as it finishes and resumes where it stopped.

The trials are stand-ins (`_run_one` patched): these tests are about the CSV and the manifest.
"""

from __future__ import annotations

import csv

import pytest

from pipevision.errors import ProvenanceError
from pipevision.mission.trial import TrialConfig, TrialResult
from pipevision.runs import campaign

COND = "dvl_filtered_compensation"


class Stop(Exception):
    pass


@pytest.fixture
def trials(monkeypatch):
    """Patched trials: record the seeds run; raise Stop at the seed in `stop_at`."""
    state = {"ran": [], "stop_at": None}

    def fake(condition, config):
        if config.seed == state["stop_at"]:
            raise Stop
        state["ran"].append(config.seed)
        values = (1.0, 5.0, 6.0, 9.0, 0.01 * config.seed, 0.02, 0.01, 0.9, 90, 0.05, 0.02,
                  0.03, 10.0)  # fmt: skip
        return TrialResult(
            condition.name, config.seed, config.seed % 2 == 0, "", *values, scheme=config.scheme
        )

    monkeypatch.setattr(campaign, "_run_one", fake)
    return state


def _seeds(path):
    with path.open(newline="") as fh:
        return [int(r["seed"]) for r in csv.DictReader(fh)]


def test_an_interrupted_campaign_keeps_its_rows_and_resumes_with_the_rest(tmp_path, trials):
    trials["stop_at"] = 3
    with pytest.raises(Stop):
        campaign.run_campaign(tmp_path, [COND], n=6, workers=1, config=TrialConfig())
    assert _seeds(tmp_path / "campaign.csv") == [0, 1, 2]  # written as they finished
    assert (tmp_path / "manifest.json").is_file()
    with (tmp_path / "campaign.csv").open("a") as fh:
        fh.write(f"{COND},3,Tr")  # a row cut off by the interruption: no line end
    trials.update(stop_at=None, ran=[])
    out = campaign.run_campaign(tmp_path, [COND], n=6, workers=1, config=TrialConfig())
    assert trials["ran"] == [3, 4, 5]
    assert _seeds(out.csv_path) == [0, 1, 2, 3, 4, 5]
    assert [r.success for r in out.results] == [True, False] * 3
    # once complete, a rerun runs nothing and writes the same CSV
    before = out.csv_path.read_text()
    trials["ran"] = []
    campaign.run_campaign(tmp_path, [COND], n=6, workers=1, config=TrialConfig())
    assert trials["ran"] == [] and out.csv_path.read_text() == before


@pytest.mark.parametrize(
    ("change", "words"),
    [
        ({"seed": 2}, "config field seed 0 -> 2"),
        ({"n": 3}, "config field n 2 -> 3"),
        ({"config": TrialConfig(image_scale=0.5)}, "config field trial.image_scale 0.25 -> 0.5"),
        ({"schemes": ["sequential"]}, "config field schemes"),
    ],
)
def test_a_rerun_with_other_settings_is_refused_naming_the_change(tmp_path, trials, change, words):
    kw = {"n": 2, "workers": 1, "config": TrialConfig(), **change}
    campaign.run_campaign(tmp_path, [COND], n=2, workers=1, config=TrialConfig())
    with pytest.raises(ProvenanceError, match=words) as err:
        campaign.run_campaign(tmp_path, [COND], **kw)
    assert "--no-resume" in str(err.value)
    # the worker count is not a setting of the results; --no-resume starts afresh
    campaign.run_campaign(tmp_path, [COND], n=2, workers=3, config=TrialConfig())
    trials["ran"] = []
    campaign.run_campaign(tmp_path, [COND], resume=False, **kw)
    assert len(trials["ran"]) == len(_seeds(tmp_path / "campaign.csv"))


def test_a_csv_without_a_manifest_is_not_resumed(tmp_path, trials):
    (tmp_path / "campaign.csv").write_text("condition,seed\n")
    with pytest.raises(ProvenanceError, match="manifest.json"):
        campaign.run_campaign(tmp_path, [COND], n=1, workers=1, config=TrialConfig())
