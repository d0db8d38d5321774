"""The checks the hostile corpus added, one by one and in process (the corpus itself runs
them through make: tests/hostile/test_hostile.py)."""

from __future__ import annotations

import _hostile_base as base
import pytest

from pipeline.core.errors import IngestError, ManifestError
from pipeline.core.manifest import load_campaign, run_slug
from pipeline.ingest.loadcell import read_csv_frame
from pipeline.ingest.qtm import read_qtm


def test_a_csv_that_ends_mid_row_is_refused_a_complete_last_row_is_not(tmp_path):
    p = tmp_path / "log.csv"
    p.write_text("t,a,b\n0.0,1,2\n0.1,3")
    with pytest.raises(IngestError, match=r"last line has 2 of the header's 3 cells"):
        read_csv_frame(p)
    p.write_text("t,a,b\n0.0,1,2\n0.1,3,4")  # no final newline, but whole
    assert read_csv_frame(p).shape == (2, 3)


def test_a_qtm_export_shorter_than_its_frame_count_is_refused(tmp_path):
    text = base.qtm_text(n=50)
    p = tmp_path / "run.tsv"
    p.write_text(text)
    assert len(read_qtm(p)) == 50
    p.write_text("\n".join(text.splitlines()[:-10]) + "\n")
    with pytest.raises(IngestError, match=r"40 data lines, but NO_OF_FRAMES \(line 1\) says 50"):
        read_qtm(p)


def _manifest(tmp_path, runs: str):
    (tmp_path / "ok.bag").write_bytes(b"")
    (tmp_path / "campaign.toml").write_text(runs)
    return tmp_path / "campaign.toml"


def test_two_runs_in_one_folder_and_one_topic_as_two_bodies_are_refused(tmp_path):
    clash = base.measurement("a b", "ok.bag") + base.measurement(run_slug("a b"), "ok.bag")
    with pytest.raises(ManifestError, match=r"would go to the folder 'a_b-[0-9a-f]{8}'"):
        load_campaign(_manifest(tmp_path, clash))
    case = base.measurement("Run", "ok.bag") + base.measurement("run", "ok.bag")
    with pytest.raises(ManifestError, match=r"runs.run: its files would go to the folder"):
        load_campaign(_manifest(tmp_path, case))  # one folder on a case-blind disk
    twice = base.measurement("x", "ok.bag", '{ A = "/A/pose", B = "/A/pose" }')
    with pytest.raises(ManifestError, match=r"runs.x.bodies: A and B both name '/A/pose'"):
        load_campaign(_manifest(tmp_path, twice))
    fine = base.measurement("x", "ok.bag") + base.measurement("a b", "ok.bag")
    assert set(load_campaign(_manifest(tmp_path, fine)).runs) == {"x", "a b"}
