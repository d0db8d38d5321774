"""A bad setting in a campaign manifest is one line naming the manifest key and its value,
exit 2, nothing written, raw/ untouched: through ``filter-run`` and ``ingest-run`` with real
broken manifests."""

from __future__ import annotations

import hashlib
import shutil
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "ingest"))
from _campaign import make_campaign

from pipeline.cli import main


@pytest.fixture(scope="module")
def good(tmp_path_factory) -> Path:
    """A campaign folder with its hydro mocap ingested (100 Hz) under processed/."""
    camp = make_campaign(tmp_path_factory.mktemp("good") / "camp").parent
    assert main(["ingest-run", str(camp / "campaign.toml"), "hydro", "--stream", "mocap",
                 "--out", str(camp.parent / "processed" / "mocap.parquet")]) == 0
    return camp


def _digest(folder: Path) -> dict[str, str]:
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def broken(good: Path, tmp_path: Path, monkeypatch, old: str, new: str) -> Path:
    """A copy of the campaign whose manifest has ``old`` replaced by ``new``; the working
    directory is the copy's parent (so the manifest is named ``camp/campaign.toml``)."""
    camp = tmp_path / "camp"
    shutil.copytree(good, camp)
    shutil.copytree(good.parent / "processed", tmp_path / "processed")
    text = (camp / "campaign.toml").read_text()
    assert old in text
    (camp / "campaign.toml").write_text(text.replace(old, new, 1))
    monkeypatch.chdir(tmp_path)
    return camp


def fails(capsys, camp: Path, argv: list[str], out: Path) -> str:
    before = _digest(camp)
    assert main(argv) == 2
    err = capsys.readouterr().err
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert not out.exists()
    assert _digest(camp) == before  # raw/ untouched
    return lines[0]


FILTER_RUN = ["filter-run", "camp/campaign.toml", "hydro", "--stream", "mocap",
              "--in", "processed/mocap.parquet", "--out", "processed/filtered.parquet"]


def test_bad_cutoff_of_one_run_names_the_runs_key(capsys, good, tmp_path, monkeypatch):
    camp = broken(good, tmp_path, monkeypatch, 'pwm_channels = ["A.T1", "B.T1"]\n',
                  'pwm_channels = ["A.T1", "B.T1"]\n[runs.hydro.filter]\nmocap_cutoff_hz = 80\n')
    line = fails(capsys, camp, FILTER_RUN, tmp_path / "processed" / "filtered.parquet")
    assert line == ("error: camp/campaign.toml: runs.hydro.filter.mocap_cutoff_hz = 80: above "
                    "the Nyquist frequency (50 Hz) of the 100 Hz stream; choose less than 50")


def test_bad_campaign_default_cutoff_names_the_default_key(capsys, good, tmp_path,
                                                            monkeypatch):
    camp = broken(good, tmp_path, monkeypatch, "mocap_cutoff_hz = 5.0", "mocap_cutoff_hz = 60.0")
    line = fails(capsys, camp, FILTER_RUN, tmp_path / "processed" / "filtered.parquet")
    assert line == ("error: camp/campaign.toml: filter.mocap_cutoff_hz = 60.0: above the "
                    "Nyquist frequency (50 Hz) of the 100 Hz stream; choose less than 50")


@pytest.mark.parametrize("command", ["filter-run", "ingest-run"])
def test_zero_max_gap_is_refused_by_the_manifest(capsys, good, tmp_path, monkeypatch,
                                                 command):
    camp = broken(good, tmp_path, monkeypatch, "max_gap_s = 0.2", "max_gap_s = 0")
    out = tmp_path / "processed" / "filtered.parquet"
    argv = FILTER_RUN if command == "filter-run" else [
        "ingest-run", "camp/campaign.toml", "hydro", "--stream", "mocap", "--out", str(out)]
    line = fails(capsys, camp, argv, out)
    assert line == ("error: camp/campaign.toml: filter.max_gap_s = 0: must be positive (the "
                    "longest gap interpolated), got 0 s")


def test_zero_max_gap_option_names_the_option(capsys, good, tmp_path, monkeypatch):
    camp = broken(good, tmp_path, monkeypatch, "max_gap_s = 0.2", "max_gap_s = 0.2")
    out = tmp_path / "o.parquet"
    line = fails(capsys, camp, ["filter", "processed/mocap.parquet", "--out", str(out),
                                "--max-gap", "0"], out)
    assert line == ("error: processed/mocap.parquet: --max-gap-s = 0.0: must be positive (the "
                    "longest gap interpolated), got 0 s")


def test_renamed_key_names_the_new_key(capsys, good, tmp_path, monkeypatch):
    camp = broken(good, tmp_path, monkeypatch, "rating_kg = 18.0",
                  "rating_kg = 18.0\nneutral_pwm = 1500.0")
    line = fails(capsys, camp, FILTER_RUN, tmp_path / "processed" / "filtered.parquet")
    assert line == ("error: camp/campaign.toml: loadcell.neutral_pwm: renamed to neutral_pwm_us "
                    "(units in the name; see docs/formats.md)")
