"""The full demo campaign (what `make` generates as raw/demo): size, determinism, ingest."""

from __future__ import annotations

import filecmp
import tomllib
from pathlib import Path

import numpy as np
import pytest

from pipeline.synth import generate_campaign

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def full(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("full") / "demo"
    generate_campaign(root, 1)
    return root


def test_full_campaign_is_deterministic_and_small(full: Path, tmp_path: Path) -> None:
    again = tmp_path / "demo"
    result = generate_campaign(again, 1)
    files = sorted(str(p.relative_to(full)) for p in full.rglob("*") if p.is_file())
    assert list(result.files) == files
    _, mismatch, errors = filecmp.cmpfiles(full, again, files, shallow=False)
    assert mismatch == [] and errors == []
    assert result.size_bytes < 30e6


def test_full_campaign_has_the_lab_week(full: Path) -> None:
    from pipeline.core.manifest import load_campaign
    from pipeline.ingest.dispatch import ingest_run

    truth = tomllib.loads((full / "truth.toml").read_text())
    c = load_campaign(full)
    assert [r.name for r in c.runs_of_kind("hydrostatic")] == [
        f"hydrostatic_{i}" for i in range(1, 6)]
    for run in c.runs.values():
        d = truth["runs"][run.name]
        if run.kind == "thrust":
            table = ingest_run(c, run.name, "loadcell").table
            assert np.median(np.diff(table["t"])) == pytest.approx(0.005)
            levels = d["levels_us"]
            assert levels[:11] == [1500.0 + 20 * i for i in range(11)]
            if d["reverse"]:
                assert min(levels) == 1300.0 and levels[-1] == 1500.0
            continue
        table = ingest_run(c, run.name, "mocap").table
        assert table["t"].iloc[-1] == pytest.approx(d["duration_s"], abs=0.01)
        if run.kind == "hydrostatic":
            assert 40.0 <= d["duration_s"] <= 60.0
            assert 10.0 <= abs(d["release_offset_deg"]) <= 35.0
            held = table["t"] < d["release_time_s"] - 0.05
            roll = np.degrees(np.nanmean(table.loc[held, "A.roll"]))
            assert roll == pytest.approx(d["release_roll_deg"]["A"], abs=0.05)
        else:
            pwm = ingest_run(c, run.name, "pwm").table
            assert pwm["A.T1"].max() == 1550.0
    offsets = [truth["runs"][f"hydrostatic_{i}"]["release_offset_deg"] for i in range(1, 6)]
    assert len(set(offsets)) == 5 and min(offsets) < 0 < max(offsets)
