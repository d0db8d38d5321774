"""Messages that match the case: the command line's advice names options, the
manifest's names keys, and both point at docs/formats.md for the keys."""

from __future__ import annotations

from pathlib import Path

from pipeline.cli import main

ROOT = Path(__file__).resolve().parents[2]
BAG = ROOT / "tests/data/vicon_transformstamped.bag"


def _error(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    return err[0]


def test_a_bag_without_bodies_lists_its_topics(tmp_path, capsys):
    assert main(["ingest", "mocap", str(BAG), "--out", str(tmp_path / "m.parquet")]) == 2
    line = _error(capsys)
    assert "--body NAME=TOPIC" in line
    assert "/vicon/t265_tracker/t265_tracker (geometry_msgs/msg/TransformStamped)" in line
    assert "/camera/odom/sample (nav_msgs/msg/Odometry)" in line
    assert not (tmp_path / "m.parquet").exists()


def test_csv_columns_missing_on_the_command_line_name_options(tmp_path, capsys):
    csv = tmp_path / "pose.csv"
    csv.write_text("time,x,y\n0,1,2\n0.1,1,2\n")
    assert main(["ingest", "mocap", str(csv), "--body", "A=rov", "--csv", "time_column=time",
                 "--out", str(tmp_path / "m.parquet")]) == 2
    line = _error(capsys)
    assert "--body NAME=PREFIX or --csv columns.NAME.x=COLUMN" in line
    assert "docs/formats.md" in line and "manifest" not in line and ".py" not in line


def test_csv_columns_missing_from_a_manifest_name_its_key(tmp_path, capsys):
    (tmp_path / "pose.csv").write_text("time,x,y\n0,1,2\n0.1,1,2\n")
    (tmp_path / "campaign.toml").write_text(
        '[runs.r]\nkind = "measurement"\nfiles = ["pose.csv"]\nbodies = { A = "rov" }\n'
        '[runs.r.csv]\ntime_column = "time"\n')
    assert main(["ingest-run", str(tmp_path / "campaign.toml"), "r", "--stream", "mocap",
                 "--out", str(tmp_path / "m.parquet")]) == 2
    line = _error(capsys)
    assert "[runs.r.csv.columns]" in line and "docs/formats.md" in line


def test_an_incomplete_initial_table_names_what_it_lacks(tmp_path):
    """'[initial.amcl] missing' read as if the table were absent; it has no position."""
    import pytest

    import model
    from model.errors import ScenarioError

    vehicles = ROOT / "model/scenarios/vehicles"
    module = next(vehicles.glob("*.toml"))
    s = tmp_path / "s.toml"
    s.write_text(f'duration = 1.0\nrate = 10.0\n[modules.amcl]\nparams = "{module}"\n'
                 '[initial.amcl]\nrpy_deg = [0, 0, 0]\n')
    with pytest.raises(ScenarioError) as err:
        model.load_scenario(s)
    assert "missing key 'position' in [initial.amcl] (the table is there" in err.value.message
    assert "docs/formats.md" in err.value.message
