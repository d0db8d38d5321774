"""The manifest's command units and mean window in seconds, through ingest-run, filter-run
and thrust-run (what make calls): a Crazyflie-format thrust run in counts and grams."""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "thrust"))
from crazyflie_data import FILE, K_Q

from pipeline.cli import main

MANIFEST = """
[vehicles.cf]
params = "v.toml"

[filter]
loadcell_cutoff_hz = 2.0
{filter}

[loadcell]
cells = ["weight[g]"]           # grams: the name states it (units = "gf")

time_column = false
sample_rate_hz = 10.0
pwm_column = "pwm"
{loadcell}

[runs.cf_thrust]
kind = "thrust"
vehicle = "cf"
files = ["data_static_crazyflie.csv"]
"""
COUNTS = 'command_unit = "counts"\ncommand_full_scale = 65535'


def _campaign(root: Path, loadcell: str = COUNTS, filt: str = "mean_window_s = 2.5") -> Path:
    root.mkdir(parents=True, exist_ok=True)
    (root / "v.toml").write_text("name = 'cf'\n")
    shutil.copy(FILE, root / FILE.name)
    manifest = root / "campaign.toml"
    manifest.write_text(MANIFEST.format(loadcell=loadcell, filter=filt))
    return manifest


def _build(manifest: Path) -> tuple[int, Path]:
    out = manifest.parent / "processed"
    ingested, filtered, fit = (out / "loadcell.parquet", out / "loadcell_filtered.parquet",
                               out / "thrust_fit.json")
    for argv in (["ingest-run", manifest, "cf_thrust", "--stream", "loadcell", "--out",
                  ingested],
                 ["filter-run", manifest, "cf_thrust", "--stream", "loadcell", "--in",
                  ingested, "--out", filtered],
                 ["thrust-run", manifest, "cf_thrust", "--in", filtered, "--out", fit]):
        status = main([str(a) for a in argv])
        if status:
            return status, fit
    return 0, fit


def test_thrust_run_in_counts_states_its_units(tmp_path: Path, capsys):
    status, fit = _build(_campaign(tmp_path))
    assert status == 0, capsys.readouterr().err
    doc = json.loads(fit.read_text())
    assert doc["command"]["unit"] == "counts" and doc["command"]["K_L_unit"] == "N/counts"
    assert doc["neutral_pwm"] == 0.0
    assert abs(doc["K_Q"] - K_Q) < 3 * doc["K_Q_se"]
    from pipeline.core.io import read_table

    report = read_table(fit.parent / "loadcell_filtered.parquet").attrs["metadata"]["filter"]
    assert report["parameters"]["mean_window"] == 25  # 2.5 s at 10 Hz


@pytest.mark.parametrize(("loadcell", "filt", "message"), [
    ('command_unit = "counts"', "", "command_full_scale: raw counts need their full scale"),
    ('command_unit = "volts"', "", "loadcell.command_unit = \"volts\": must be one "
                                            "of us, counts, percent, rpm"),
    (COUNTS + "\nneutral_pwm_us = 0", "", "neutral_pwm_us: is in us; with command_unit = "
                                          "'counts' give neutral_command"),
    ("", "", "PWM ranges 0..45000 us, outside any plausible command"),
    (COUNTS, "mean_window = 500", "filter.mean_window: renamed to mean_window_s"),
    (COUNTS, "mean_window_s = 0", "filter.mean_window_s = 0: must be positive"),
    (COUNTS, "mean_window_s = 12.0", "mean_window_s = 12.0: the mean filter spans 12 s (120 "
                                     "samples at 10 Hz), longer than the shortest command "
                                     "plateau (10 s at 5000 counts)"),
])
def test_bad_command_settings_are_one_line_naming_the_key(tmp_path: Path, capsys, loadcell,
                                                           filt, message):
    status, fit = _build(_campaign(tmp_path, loadcell, filt))
    err = capsys.readouterr().err
    assert status == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], err
    assert not fit.exists()
