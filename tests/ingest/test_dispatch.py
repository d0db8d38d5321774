"""Reader dispatch by file, and the per-run ingest of every stream from a manifest."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from _campaign import PWM_DELAY_S, make_campaign

from pipeline.core.errors import IngestError, ManifestError
from pipeline.core.manifest import load_campaign
from pipeline.ingest.dispatch import ingest_run, is_bag, mocap_format, read_mocap

REAL_BAG = Path(__file__).resolve().parents[1] / "data" / "vicon_transformstamped.bag"


@pytest.fixture(scope="module")
def campaign(tmp_path_factory):
    return load_campaign(make_campaign(tmp_path_factory.mktemp("camp")))


@pytest.mark.parametrize("name, fmt", [("a.bag", "ros1"), ("a.mcap", "ros2"), ("a.db3", "ros2"),
                                       ("a.TSV", "qtm"), ("a.csv", "csv")])
def test_format_by_suffix(name, fmt):
    assert mocap_format(name) == fmt


def test_format_of_folders_and_unknown(tmp_path):
    bag = tmp_path / "rosbag2"
    bag.mkdir()
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information: {}\n")
    assert mocap_format(bag) == "ros2" and is_bag(bag)
    with pytest.raises(IngestError, match="a folder that is not a ROS2 bag"):
        mocap_format(tmp_path)
    with pytest.raises(IngestError, match=r"unknown motion-capture format '\.dat'"):
        mocap_format(tmp_path / "x.dat")
    assert not is_bag(tmp_path / "x.tsv")


def test_mocap_stream_of_a_bag_run(campaign):
    res = ingest_run(campaign, "hydro", "mocap")
    assert list(res.table.columns[:4]) == ["t", "A.x", "A.y", "A.z"]
    assert len(res.table) == 500
    np.testing.assert_allclose(res.table["t"], np.arange(500) / 100.0, atol=1e-9)
    assert res.metadata["absolute_start"] == pytest.approx(1.7e9)
    assert res.metadata["run"] == "hydro"
    assert res.parameters["format"] == "ros1" and res.parameters["bodies"]["B"] == "/B/pose"
    assert res.inputs == (str(campaign.root / "hydro.bag"), str(campaign.manifest))


def test_pwm_stream_is_on_the_mocap_clock(campaign):
    res = ingest_run(campaign, "hydro", "pwm")
    assert list(res.table.columns) == ["t", "A.T1", "B.T1"]
    np.testing.assert_allclose(res.table["t"], PWM_DELAY_S + 0.1 * np.arange(40), atol=1e-6)
    np.testing.assert_array_equal(res.table["A.T1"], 1500 + np.arange(40))
    np.testing.assert_array_equal(res.table["B.T1"], 1500 - np.arange(40))
    assert res.metadata["absolute_start"] == pytest.approx(1.7e9)
    assert res.metadata["pwm_absolute_start"] == pytest.approx(1.7e9 + PWM_DELAY_S)


def test_qtm_and_csv_runs(campaign):
    qtm = ingest_run(campaign, "qtm", "mocap")
    assert qtm.parameters["format"] == "qtm" and len(qtm.table) == 400
    csv = ingest_run(campaign, "csvrun", "mocap")
    assert csv.metadata["absolute_start"] == pytest.approx(50.0)
    np.testing.assert_allclose(csv.table[["A.x", "A.y", "A.z"]],
                               qtm.table[["A.x", "A.y", "A.z"]], atol=1e-6)
    np.testing.assert_allclose(np.abs(np.einsum(
        "ij,ij->i", csv.table[["A.qw", "A.qx", "A.qy", "A.qz"]].to_numpy(),
        qtm.table[["A.qw", "A.qx", "A.qy", "A.qz"]].to_numpy())), 1.0, atol=1e-9)


def test_loadcell_stream(campaign):
    res = ingest_run(campaign, "thrust", "loadcell")
    assert list(res.table.columns) == ["t", "pwm", "cell_1", "cell_2", "thrust"]
    assert res.table.loc[res.table.t > 6, "thrust"].mean() == pytest.approx(2.0, abs=0.01)
    assert res.metadata["rating_kg"] == 18.0 and res.metadata["resolution_n"] == 0.005
    assert res.parameters["loadcell"]["cells"] == ("c1", "c2")


@pytest.mark.parametrize("run, stream, message", [
    ("hydro", "loadcell", "a hydrodynamic run has no loadcell stream"),
    ("thrust", "mocap", "a thrust run has no mocap stream"),
    ("qtm", "pwm", r"runs\.qtm\.files: the pwm stream needs a bag"),
    ("nope", "mocap", r"no run named 'nope' \(runs: hydro, qtm, csvrun, thrust\)"),
    ("hydro", "imu", "unknown stream 'imu'"),
])
def test_stream_errors(campaign, run, stream, message):
    with pytest.raises(ManifestError, match=message):
        ingest_run(campaign, run, stream)


def test_bag_errors_come_through(campaign):
    with pytest.raises(IngestError, match="no topic /C/pose in the bag; topics it has"):
        read_mocap(campaign.root / "hydro.bag", {"C": "/C/pose"})
    with pytest.raises(IngestError, match="file not found"):
        read_mocap(campaign.root / "gone.bag", {"A": "/A/pose"})
    with pytest.raises(IngestError, match="time_source 'record' applies to bags only"):
        read_mocap(campaign.root / "run.tsv", {}, time_source="record")


@pytest.mark.skipif(not REAL_BAG.exists(), reason="the real Vicon bag is vendored by the "
                                                  "bag readers' tests (tests/data)")
def test_real_vicon_bag_through_dispatch_and_filter():
    from pipeline.filter.filtering import FilterParams, filter_pose_table

    table = read_mocap(REAL_BAG, {"T": "/vicon/t265_tracker/t265_tracker"})
    assert len(table) > 50 and table["T.x"].notna().all()
    out = filter_pose_table(table, FilterParams("mocap", 5.0))
    assert out.attrs["metadata"]["filter"]["fs_hz"] == 50.0
    q = out[["T.qw", "T.qx", "T.qy", "T.qz"]].to_numpy()
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12)
