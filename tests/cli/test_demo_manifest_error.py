"""The issue's example, on a generated demo campaign: a cutoff set for one run above the
Nyquist frequency of its 250 Hz stream is one line naming the manifest key and value."""

from __future__ import annotations

import hashlib

import pytest

from pipeline.cli import main

pytestmark = pytest.mark.slow


def test_demo_cutoff_above_nyquist_names_the_runs_key(tmp_path, monkeypatch, capsys):
    from pipeline.synth.campaign import generate_campaign
    from pipeline.synth.config import SynthConfig

    generate_campaign(tmp_path / "raw" / "demo", 1, config=SynthConfig.small())
    monkeypatch.chdir(tmp_path)
    man = tmp_path / "raw" / "demo" / "campaign.toml"
    assert main(["ingest-run", "raw/demo/campaign.toml", "hydrostatic_1", "--stream", "mocap",
                 "--out", "processed/mocap.parquet"]) == 0
    text = man.read_text()
    start = text.index("[runs.hydrostatic_1]")
    end = text.index("\n[runs.", start + 1)
    man.write_text(text[:end] + "\n[runs.hydrostatic_1.filter]\nmocap_cutoff_hz = 200\n"
                   + text[end:])
    before = {p: hashlib.sha256(p.read_bytes()).hexdigest()
              for p in (tmp_path / "raw").rglob("*") if p.is_file()}
    capsys.readouterr()
    assert main(["filter-run", "raw/demo/campaign.toml", "hydrostatic_1", "--stream", "mocap",
                 "--in", "processed/mocap.parquet", "--out", "processed/filtered.parquet"]) == 2
    assert capsys.readouterr().err == (
        "error: raw/demo/campaign.toml: runs.hydrostatic_1.filter.mocap_cutoff_hz = 200: above "
        "the Nyquist frequency (125 Hz) of the 250 Hz stream; choose less than 125\n")
    assert not (tmp_path / "processed" / "filtered.parquet").exists()
    assert before == {p: hashlib.sha256(p.read_bytes()).hexdigest()
                      for p in (tmp_path / "raw").rglob("*") if p.is_file()}
