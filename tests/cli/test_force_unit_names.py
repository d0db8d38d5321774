"""A force unit written in a column's name against the one declared, through the stages make
calls (ingest-run, filter-run, thrust-run) and the standalone commands, and the fit's
plausibility warnings on the thrust page.

Files: tests/data/crazyflie_loadcell (a 10 Hz ``weight[g]`` log, generated: see its README)
and tests/data/weight_g (a real stand's steps, its ``Thrust (gf)`` column named
``weight[g]``: see its README).
"""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "thrust"))
from crazyflie_data import FILE, G0, thrust_n

from pipeline.cli import main
from pipeline.core.forceunits import UNIT_WORDS
from pipeline.core.layout import run_paths
from pipeline.core.manifest import load_campaign

DATA = Path(__file__).resolve().parents[1] / "data"
STEPS = DATA / "weight_g" / "steps_weight_g.csv"
STAND = DATA / "rcbenchmark_steps" / "StepsTest_2020-05-22_102946.csv"
CF_MASS_KG = 0.027  #: a Crazyflie 2.1's mass, kg
MANIFEST = """
[vehicles.cf]
params = "cf.toml"

[filter]
loadcell_cutoff_hz = 2.0
mean_window_s = 2.5

[loadcell]
cells = ["{cell}"]
{units}
time_column = false
sample_rate_hz = 10.0
pwm_column = "pwm"
command_unit = "counts"
command_full_scale = 65535

[runs.cf_thrust]
kind = "thrust"
vehicle = "cf"
files = ["log.csv"]
{run_table}
"""


def _campaign(root: Path, *, cell: str = "weight[g]", units: str = "", run_table: str = "",
              log: pd.DataFrame | None = None, mass: float | None = CF_MASS_KG) -> Path:
    """A Crazyflie thrust campaign over the fixture log (its force column named ``cell``)."""
    root.mkdir(parents=True, exist_ok=True)
    (root / "cf.toml").write_text("name = 'cf'\n" + ("" if mass is None else f"mass = {mass}\n"))
    if log is None and cell == "weight[g]":
        shutil.copy(FILE, root / "log.csv")
    else:
        table = pd.read_csv(FILE) if log is None else log
        table.rename(columns={"weight[g]": cell}).to_csv(root / "log.csv", index=False)
    manifest = root / "campaign.toml"
    manifest.write_text(MANIFEST.format(cell=cell, units=units, run_table=run_table))
    return manifest


def _build(manifest: Path) -> tuple[int, dict[str, Path]]:
    """ingest-run, filter-run and thrust-run as make calls them; (status, the outputs)."""
    campaign = load_campaign(manifest)
    run = campaign.runs["cf_thrust"]
    out = {k: Path(v) for k, v in
           run_paths(campaign, run, manifest.parent / "processed").roles().items()}
    for argv in (["ingest-run", manifest, run.name, "--stream", "loadcell", "--out",
                  out["loadcell"]],
                 ["filter-run", manifest, run.name, "--stream", "loadcell", "--in",
                  out["loadcell"], "--out", out["loadcell_filtered"]],
                 ["thrust-run", manifest, run.name, "--in", out["loadcell_filtered"],
                  "--out", out["fit"]]):
        status = main([str(a) for a in argv])
        if status:
            return status, out
    return 0, out


def _page(manifest: Path) -> str:
    """The run's thrust page, rendered from its processed files."""
    from pipeline.core.io import Provenance
    from pipeline.report.inputs import load_run
    from pipeline.report.run_page import run_page
    from pipeline.report.views import provenance_view

    campaign = load_campaign(manifest)
    data = load_run(campaign, campaign.runs["cf_thrust"], manifest.parent / "processed")
    prov = provenance_view(Provenance("test", (str(manifest),), {}).record(), "test")
    return run_page(campaign, data, prov)


def _one_error(err: str) -> str:
    lines = [x for x in err.strip().splitlines() if x.startswith("error:")]
    assert len(lines) == 1, err
    return lines[0]


# --- the unit a name states against the declared one ---------------------------------------


@pytest.mark.parametrize(("units", "run_table", "key"), [
    ('units = "N"', "", 'loadcell.units = "N"'),
    ("", '[runs.cf_thrust.loadcell]\nunits = "N"', 'runs.cf_thrust.loadcell.units = "N"'),
])
def test_grams_in_the_name_against_units_n_is_one_line_and_writes_nothing(
        tmp_path: Path, capsys, units: str, run_table: str, key: str):
    manifest = _campaign(tmp_path, units=units, run_table=run_table)
    status, out = _build(manifest)
    line = _one_error(capsys.readouterr().err)
    assert status == 2
    # the file, the column, the key as written and both units, in one line
    assert "log.csv" in line and "'weight[g]'" in line and key in line, line
    assert "grams-force (gf)" in line and "newtons" in line, line
    assert 'units = "gf"' in line, line  # what to write instead
    assert not any(p.exists() for p in out.values())
    assert not list((tmp_path / "processed").rglob("*.parquet"))


@pytest.mark.parametrize("units", ["", 'units = "gf"'])
def test_grams_read_as_the_name_states_or_as_declared_alike(tmp_path: Path, capsys,
                                                            units: str):
    manifest = _campaign(tmp_path, units=units)
    status, out = _build(manifest)
    assert status == 0, capsys.readouterr().err
    doc = json.loads(out["fit"].read_text())
    peak = max(p["mean"] for p in doc["plateaus"])
    assert peak == pytest.approx(thrust_n(np.array([45000.0]))[0], rel=0.03)  # 0.116 N, not 11.9
    assert doc["plausibility"]["warnings"] == [] and not doc.get("warnings")
    notes = " ".join(doc["notes"])
    # undeclared: the note says which unit was read and why; declared: no such note
    assert ("read in grams-force (gf), the unit its name states" in notes) is (units == "")


def test_a_cell_stating_no_unit_is_read_in_the_stated_default(tmp_path: Path, capsys):
    # the same grams in a column named "load": N is assumed, said in the notes, and the
    # curve, 102 times too high, is far beyond the Crazyflie's weight: the page warns
    manifest = _campaign(tmp_path, cell="load")
    status, out = _build(manifest)
    assert status == 0, capsys.readouterr().err
    doc = json.loads(out["fit"].read_text())
    assert any("'load' read in newtons (N), the default: its name states no unit" in n
               for n in doc["notes"]), doc["notes"]
    weight = CF_MASS_KG * G0
    check = doc["plausibility"]
    assert check["weight_n"] == pytest.approx(weight)
    assert check["peak_n"] / weight > 40  # 11.9 N against 0.265 N
    assert len(check["warnings"]) == 1 and check["warnings"] == doc["warnings"]
    assert "times the vehicle's weight" in doc["warnings"][0]
    assert "cf.toml" in [Path(i["path"]).name for i in doc["provenance"]["inputs"]]
    page = _page(manifest)
    assert 'id="s-checks"' in page and "times the vehicle&#39;s weight" in page


def test_a_vehicle_without_a_mass_is_not_weighed_and_says_so(tmp_path: Path, capsys):
    manifest = _campaign(tmp_path, cell="load", mass=None)
    status, out = _build(manifest)
    assert status == 0, capsys.readouterr().err
    doc = json.loads(out["fit"].read_text())
    assert doc["plausibility"]["weight_n"] is None and not doc.get("warnings")
    assert any("cf.toml states no positive mass; the fit is not checked against the "
               "vehicle's weight" in n for n in doc["notes"]), doc["notes"]


def test_a_log_of_noise_only_warns_that_the_curve_is_noise(tmp_path: Path, capsys):
    # the thruster never ran: the cell shows its offset and white noise at every command
    # (seed 20261225, used nowhere else)
    log = pd.read_csv(FILE)
    rng = np.random.default_rng(20261225)
    log["weight[g]"] = np.round(0.8 + 0.2 * rng.standard_normal(len(log)), 4)
    manifest = _campaign(tmp_path, log=log)
    status, out = _build(manifest)
    assert status == 0, capsys.readouterr().err
    doc = json.loads(out["fit"].read_text())
    check = doc["plausibility"]
    assert check["peak_n"] < 3 * check["noise_n"], check
    assert len(doc["warnings"]) == 1 and "the curve is drawn through noise" in doc["warnings"][0]
    assert "through noise" in _page(manifest)


def test_the_campaigns_cells_stated_unit_is_not_carried_to_a_runs_other_cells(tmp_path: Path):
    manifest = _campaign(tmp_path, run_table='[runs.cf_thrust.loadcell]\ncells = ["load"]')
    campaign = load_campaign(manifest)
    assert campaign.runs["cf_thrust"].loadcell.units == "N"  # not the campaign's gf
    assert load_campaign(_campaign(tmp_path / "b")).runs["cf_thrust"].loadcell.units == "gf"


# --- the standalone commands ---------------------------------------------------------------


def test_the_weight_g_table_is_the_real_stands_two_columns():
    # tests/data/weight_g/README.md: the real export's columns, renamed, values unchanged
    real = pd.read_csv(STAND, encoding="utf-8-sig")
    ours = real[["ESC signal (µs)", "Thrust (gf)"]].rename(
        columns={"ESC signal (µs)": "pwm", "Thrust (gf)": "weight[g]"})
    assert ours.to_csv(index=False) == STEPS.read_text(encoding="utf-8")


def test_thrust_on_the_real_steps_reads_the_grams_its_name_states(tmp_path: Path, capsys):
    out = tmp_path / "fit.json"
    assert main(["thrust", str(STEPS), "--out", str(out)]) == 0, capsys.readouterr().err
    doc = json.loads(out.read_text())
    table = pd.read_csv(STEPS)
    # the largest point, 48.5 gf = 0.476 N; read as N it would be 48.5
    top = float(table["weight[g]"].max()) * G0 / 1000.0
    assert doc["plausibility"]["peak_n"] == pytest.approx(top, rel=0.1)
    assert any("'weight[g]' read in grams-force (gf), the unit its name states" in n
               for n in doc["notes"])


@pytest.mark.parametrize(("mass", "warns"), [(0.001, True), (0.06, False)])
def test_thrust_vehicle_mass_bounds_the_peak(tmp_path: Path, capsys, mass: float, warns: bool):
    # 0.44 N peak: 45 times a 1 g vehicle's weight, 0.76 times a 60 g one's
    out = tmp_path / "fit.json"
    assert main(["thrust", str(STEPS), "--out", str(out), "--vehicle-mass-kg", str(mass)]) == 0
    doc = json.loads(out.read_text())
    assert bool(doc.get("warnings")) is warns, doc.get("warnings")


@pytest.mark.parametrize("argv", [
    ["thrust", "{steps}", "--force-unit", "N", "--out", "{out}"],
    ["thrust", "{log}", "--sample-rate-hz", "10", "--command-unit", "counts",
     "--command-full-scale", "65535", "--force-unit", "kgf", "--out", "{out}"],
    ["ingest", "loadcell", "{log}", "--cells", "weight[g]", "--units", "N", "--out", "{out}"],
    # the real stand export: its Thrust (gf) trips, its Torque (N·m) does not
    ["thrust", "{stand}", "--force-unit", "N", "--out", "{out}"],
])
def test_an_option_contradicting_the_name_is_one_line(tmp_path: Path, capsys, argv):
    out = tmp_path / "out.json"
    if argv[0] == "ingest":
        out = tmp_path / "out.parquet"
    args = [a.format(steps=STEPS, log=FILE, stand=STAND, out=out) for a in argv]
    assert main(args) == 2
    line = _one_error(capsys.readouterr().err)
    column = "Thrust (gf)" if args[1] == str(STAND) else "weight[g]"
    assert f"{column!r} states grams-force (gf)" in line, line
    declared = args[args.index("--force-unit" if "--force-unit" in args else "--units") + 1]
    assert Path(args[1]).name in line and f"declares {UNIT_WORDS[declared]}" in line, line
    assert not out.exists()


def test_cells_stating_different_units_are_refused_without_a_declared_one(tmp_path: Path,
                                                                          capsys):
    log = tmp_path / "mixed.csv"
    log.write_text("t,pwm,a[g],b_N\n0.0,1500,1.0,1.0\n0.1,1500,1.0,1.0\n")
    out = tmp_path / "out.parquet"
    assert main(["ingest", "loadcell", str(log), "--cells", "a[g]", "b_N", "--out",
                 str(out)]) == 2
    line = _one_error(capsys.readouterr().err)
    assert "mixed.csv" in line and "'a[g]' states grams-force" in line
    assert "names state different units" in line and not out.exists()
