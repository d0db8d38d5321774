"""simulate-run, compare-run, compare and summarize through the CLI, good and bad input."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from pipeline.cli import main
from pipeline.core.io import Provenance, read_json, read_table, write_table

SCENARIOS = Path(__file__).resolve().parents[2] / "model" / "scenarios"
SIGMA = 1e-3

MANIFEST = """
[campaign]
name = "lab"

[runs.decay]
kind = "hydrostatic"
files = ["run.bag"]
scenario = "scenarios/hydrostatic.toml"
bodies = { A = "/A/pose", B = "/B/pose" }

[runs.late]
kind = "hydrostatic"
files = ["run.bag"]
scenario = "scenarios/hydrostatic.toml"
bodies = { A = "/A/pose", B = "/B/pose" }
release_time_s = 6.0

[runs.far]
kind = "hydrostatic"
files = ["run.bag"]
scenario = "scenarios/hydrostatic.toml"
bodies = { A = "/A/pose", B = "/B/pose" }
release_time_s = 99.0

[runs.mismatch]
kind = "hydrostatic"
files = ["run.bag"]
scenario = "scenarios/hydrostatic.toml"
bodies = { A = "/A/pose", C = "/C/pose" }
"""


@pytest.fixture(scope="module")
def campaign(tmp_path_factory, hydrostatic_truth):
    from tests.compare.conftest import make_measured

    root = tmp_path_factory.mktemp("lab")
    (root / "scenarios" / "vehicles").mkdir(parents=True)
    shutil.copy(SCENARIOS / "hydrostatic.toml", root / "scenarios")
    shutil.copy(SCENARIOS / "vehicles" / "hydrostatic.toml", root / "scenarios" / "vehicles")
    (root / "run.bag").write_bytes(b"not read by these stages")
    (root / "campaign.toml").write_text(MANIFEST)
    measured = make_measured(hydrostatic_truth, hold_s=2.0, sigma_p=SIGMA, sigma_a=SIGMA,
                             seed=11)
    data = root / "data"
    write_table(data / "measured.parquet", measured, Provenance("test"))
    write_table(data / "no_b.parquet",
                measured.drop(columns=[c for c in measured if c.startswith("B.")]),
                Provenance("test"))
    still = make_measured(hydrostatic_truth.iloc[:1], hold_s=8.0, sigma_p=SIGMA,
                          sigma_a=SIGMA, seed=12)
    write_table(data / "still.parquet", still, Provenance("test"))
    return root


def _run_ok(argv: list[str]) -> None:
    assert main([str(a) for a in argv]) == 0


def _bad(argv: list[str], capsys, match: str, out: Path) -> None:
    assert main([str(a) for a in argv]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("error: ")
    assert match in err
    assert not out.exists()
    assert not out.with_name(out.name + ".provenance.json").exists()
    if out.parent.exists():
        assert not list(out.parent.glob(f".{out.name}*"))  # no temporary file left


@pytest.fixture(scope="module")
def processed(campaign):
    man = campaign / "campaign.toml"
    proc = campaign / "processed"
    run_dir = proc / campaign.name / "decay"
    sim = run_dir / "sim.parquet"
    _run_ok(["simulate-run", man, "decay", "--measured", campaign / "data" / "measured.parquet",
             "--out", sim])
    _run_ok(["compare-run", man, "decay", "--sim", sim, "--measured",
             campaign / "data" / "measured.parquet", "--out", run_dir / "comparison.json"])
    return proc


def test_simulate_run_writes_the_sim_table_with_its_setup(processed, campaign):
    sim = read_table(processed / campaign.name / "decay" / "sim.parquet")
    meta = sim.attrs["metadata"]
    rs = meta["run_simulation"]
    assert meta["run"] == "decay" and meta["kind"] == "hydrostatic"
    assert rs["event"]["t_event"] == pytest.approx(2.0, abs=2e-3)
    assert rs["tilt"]["method"].startswith("zero")
    assert rs["initial_state"]["method"].startswith("at rest")
    assert sim["t"].iloc[0] == 0.0 and {"A.roll", "B.roll", "rod.fx"} <= set(sim.columns)
    assert sim.attrs["provenance"]["stage"] == "simulate"


def test_compare_run_writes_the_comparison_contract(processed, campaign):
    doc = read_json(processed / campaign.name / "decay" / "comparison.json")
    for key in ("run", "kind", "bodies", "window", "time_alignment", "frame_alignment",
                "channels", "mse", "free_decay", "joint_integrity", "provenance", "warnings"):
        assert key in doc
    assert doc["mse"]["primary"] / SIGMA**2 == pytest.approx(1.0, abs=0.2)
    assert doc["channels"]["A.x"]["unit"] == "m"
    assert doc["units"]["mse_angle"] == "rad^2"
    assert doc["joint_integrity"]["A-B"]["ok"]
    assert doc["provenance"]["stage"] == "compare"


def test_standalone_compare_uses_the_sim_metadata_and_a_window(processed, campaign, tmp_path):
    out = tmp_path / "c.json"
    _run_ok(["compare", processed / campaign.name / "decay" / "sim.parquet",
             campaign / "data" / "measured.parquet", "--out", out, "--window", "1:8"])
    doc = json.loads(out.read_text())
    assert doc["window"]["start"] >= 1.0 and doc["window"]["end"] <= 8.0
    assert doc["kind"] == "hydrostatic" and doc["joint_integrity"] == {}
    assert doc["mse"]["primary"] / SIGMA**2 == pytest.approx(1.0, abs=0.25)


def test_summarize_builds_the_table_ii_like_summary(processed, campaign):
    out = processed / campaign.name / "summary.json"
    # only the run that was processed: a manifest with that run alone
    man = campaign / "one" / "campaign.toml"
    man.parent.mkdir(exist_ok=True)
    shutil.copytree(campaign / "scenarios", man.parent / "scenarios", dirs_exist_ok=True)
    shutil.copy(campaign / "run.bag", man.parent)
    man.write_text(MANIFEST.split("[runs.late]")[0].replace('name = "lab"', 'name = "one"'))
    shutil.copytree(processed / campaign.name, processed / "one", dirs_exist_ok=True)
    out = processed / "one" / "summary.json"
    _run_ok(["summarize", man, "--processed", processed, "--out", out])
    doc = read_json(out)
    table = doc["mse_table"]
    assert table["unit"] == "rad^2" and table["columns"] == ["decay"]
    assert table["mean"] == pytest.approx(table["runs"]["decay"])
    assert table["paper_table_ii"] == [0.002, 0.0042, 0.0038, 0.0154, 0.0064]
    assert doc["paper_table_ii"]["mean"] == pytest.approx(0.00636)
    assert doc["runs"]["decay"]["joints_ok"] is True


def test_a_wrong_manifest_release_time_is_reported_in_the_comparison(campaign, tmp_path):
    man = campaign / "campaign.toml"
    meas = campaign / "data" / "measured.parquet"
    _run_ok(["simulate-run", man, "late", "--measured", meas, "--out", tmp_path / "s.parquet"])
    _run_ok(["compare-run", man, "late", "--sim", tmp_path / "s.parquet", "--measured", meas,
             "--out", tmp_path / "c.json"])
    doc = read_json(tmp_path / "c.json")
    assert doc["time_alignment"]["from_manifest"] is True
    assert doc["time_alignment"]["t_event"] == 6.0
    assert any("release_time_s = 6 s looks wrong: strong motion already from" in w
               for w in doc["warnings"])


def test_a_run_with_no_motion_is_one_line_and_exit_2(campaign, tmp_path, capsys):
    out = tmp_path / "sim.parquet"
    _bad(["simulate-run", campaign / "campaign.toml", "decay", "--measured",
          campaign / "data" / "still.parquet", "--out", out], capsys, "no motion found", out)


def test_a_body_missing_from_the_mocap_is_one_line_and_exit_2(campaign, tmp_path, capsys):
    out = tmp_path / "sim.parquet"
    _bad(["simulate-run", campaign / "campaign.toml", "decay", "--measured",
          campaign / "data" / "no_b.parquet", "--out", out], capsys,
         "body 'B' is missing from the pose table", out)


def test_a_scenario_not_matching_the_bodies_is_one_line_and_exit_2(campaign, tmp_path, capsys):
    out = tmp_path / "sim.parquet"
    _bad(["simulate-run", campaign / "campaign.toml", "mismatch", "--measured",
          campaign / "data" / "measured.parquet", "--out", out], capsys,
         "scenario does not match the run's bodies", out)
    out = tmp_path / "c.json"
    _bad(["compare-run", campaign / "campaign.toml", "mismatch", "--sim",
          campaign / "data" / "measured.parquet", "--measured",
          campaign / "data" / "measured.parquet", "--out", out], capsys,
         "scenario does not match the run's bodies", out)


def test_compare_needs_a_kind_without_metadata(campaign, tmp_path, capsys):
    out = tmp_path / "c.json"
    _bad(["compare", campaign / "data" / "measured.parquet",
          campaign / "data" / "measured.parquet", "--out", out], capsys, "give --kind", out)


def _pose_table(path: Path, t, positions_of) -> Path:
    from pipeline.core.posetable import pose_frame

    q = np.tile([1.0, 0.0, 0.0, 0.0], (len(t), 1))
    write_table(path, pose_frame(t, {b: (positions_of(b), q) for b in ("A", "B")}),
                Provenance("test"))
    return path


def test_a_degenerate_simulation_is_blamed_on_the_sim_file(campaign, tmp_path, capsys):
    t = np.arange(0.0, 10.0, 0.02)
    sim = _pose_table(tmp_path / "still_sim.parquet", t,
                      lambda b: np.tile([0.0, 0.0, 1.6 if b == "B" else 1.0], (len(t), 1)))
    out = tmp_path / "c.json"
    meas = campaign / "data" / "measured.parquet"
    _bad(["compare", sim, meas, "--kind", "hydrostatic", "--bodies", "A,B", "--t-event", "2",
          "--out", out], capsys, f"{sim}: no horizontal spread", out)
    _bad(["compare", sim, meas, "--kind", "hydrostatic", "--bodies", "A,B", "--t-event", "2",
          "--rotation", "rigid", "--out", out], capsys, f"{sim}: the points lie on a line", out)


def test_a_degenerate_measurement_is_blamed_on_the_measured_file(processed, campaign, tmp_path,
                                                                 capsys):
    t = np.arange(0.0, 12.0, 0.01)
    meas = _pose_table(tmp_path / "still_meas.parquet", t,
                       lambda b: np.tile([0.0, 0.0, 1.6 if b == "B" else 1.0], (len(t), 1)))
    sim = processed / campaign.name / "decay" / "sim.parquet"
    out = tmp_path / "c.json"
    _bad(["compare", sim, meas, "--out", out], capsys, f"{meas}: no horizontal spread", out)


def test_a_body_missing_from_the_simulation_names_the_sim_file(campaign, tmp_path, capsys):
    from pipeline.core.posetable import pose_frame

    t = np.arange(0.0, 10.0, 0.02)
    q = np.tile([1.0, 0.0, 0.0, 0.0], (len(t), 1))
    sim = tmp_path / "only_a.parquet"
    write_table(sim, pose_frame(t, {"A": (np.zeros((len(t), 3)), q)}), Provenance("test"))
    out = tmp_path / "c.json"
    _bad(["compare", sim, campaign / "data" / "measured.parquet", "--kind", "hydrostatic",
          "--bodies", "A,B", "--t-event", "2", "--out", out], capsys,
         f"{sim}: body 'B' is missing", out)


def test_a_manifest_setting_at_fault_is_named_with_its_key_and_value(campaign, tmp_path,
                                                                     capsys):
    out = tmp_path / "sim.parquet"
    _bad(["simulate-run", campaign / "campaign.toml", "far", "--measured",
          campaign / "data" / "measured.parquet", "--out", out], capsys,
         f"{campaign / 'campaign.toml'}: runs.far.release_time_s = 99.0: the manifest's "
         "release_time_s = 99 s lies outside the record", out)
    out = tmp_path / "c.json"
    _bad(["compare-run", campaign / "campaign.toml", "far", "--sim",
          campaign / "data" / "measured.parquet", "--measured",
          campaign / "data" / "measured.parquet", "--out", out], capsys,
         "runs.far.release_time_s = 99.0: the manifest's release_time_s", out)


def test_a_malformed_sim_record_names_the_sim_file(processed, campaign, tmp_path, capsys):
    sim = read_table(processed / campaign.name / "decay" / "sim.parquet")
    meta = dict(sim.attrs["metadata"])
    meta["run_simulation"] = {**meta["run_simulation"], "schema_version": 0}
    bad = tmp_path / "old_sim.parquet"
    write_table(bad, sim, Provenance("test"), metadata=meta)
    out = tmp_path / "c.json"
    _bad(["compare", bad, campaign / "data" / "measured.parquet", "--out", out], capsys,
         f"{bad}: a run_simulation record of schema_version 0", out)


def test_the_compare_command_does_not_import_the_runsim_command():
    import ast

    import pipeline.commands.compare as cmd

    tree = ast.parse(Path(cmd.__file__).read_text())
    names = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
    assert "pipeline.commands.runsim" not in names
