"""Plain-CSV motion capture: the [runs.X.csv] mapping, units, conventions, bad input."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from model.rotation import quat_from_rpy, rpy_from_quat
from pipeline.core.errors import IngestError, ManifestError
from pipeline.core.settings_csv import CsvPoseSpec
from pipeline.ingest.csvpose import read_csv_pose


def sample(n: int = 300, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    t = 1.7e9 + np.arange(n) / 250.0
    pos = np.column_stack([np.sin(t - t[0]), np.cos(t - t[0]), 0.1 * (t - t[0])])
    pos += 1e-5 * rng.standard_normal(pos.shape)
    rpy = np.column_stack([0.4 * np.sin(t - t[0]), 0.2 * np.cos(t - t[0]), 1.5 + 0 * t])
    return t, pos, rpy


def test_quaternion_columns_with_prefix_defaults(tmp_path):
    t, pos, rpy = sample()
    q = quat_from_rpy(*rpy.T)
    f = tmp_path / "mocap.csv"
    cols = {"stamp": t}
    for i, c in enumerate("xyz"):
        cols[f"rov.{c}"] = pos[:, i]
    for i, c in enumerate(("qw", "qx", "qy", "qz")):
        cols[f"rov.{c}"] = 2.0 * q[:, i]  # not normalised in the file
    pd.DataFrame(cols).to_csv(f, index=False)
    spec = CsvPoseSpec.from_mapping({"time_column": "stamp"}, {"A": "rov"})
    table = read_csv_pose(f, spec)
    np.testing.assert_allclose(table["t"], t - t[0], atol=1e-6)
    np.testing.assert_allclose(table[["A.x", "A.y", "A.z"]], pos, atol=1e-12)
    np.testing.assert_allclose(table[["A.qw", "A.qx", "A.qy", "A.qz"]], q, atol=1e-12)
    np.testing.assert_allclose(table[["A.roll", "A.pitch", "A.yaw"]], rpy, atol=1e-9)
    assert table.attrs["metadata"]["absolute_start"] == pytest.approx(t[0])


def test_euler_degrees_mm_ms_and_explicit_columns(tmp_path):
    t, pos, rpy = sample()
    f = tmp_path / "m.csv"
    pd.DataFrame({"time_ms": (t - t[0]) * 1000, "px": pos[:, 0] * 1000, "py": pos[:, 1] * 1000,
                  "pz": pos[:, 2] * 1000, "r": np.rad2deg(rpy[:, 0]),
                  "p": np.rad2deg(rpy[:, 1]), "yw": np.rad2deg(rpy[:, 2])}).to_csv(
        f, index=False, sep=";")
    spec = CsvPoseSpec.from_mapping(
        {"time_column": "time_ms", "time_unit": "ms", "position_unit": "mm",
         "rotation": "euler_zyx", "angle_unit": "deg", "delimiter": ";",
         "columns": {"B.x": "px", "B.y": "py", "B.z": "pz", "B.roll": "r", "B.pitch": "p",
                     "B.yaw": "yw"}},
        {"B": "unused"})
    table = read_csv_pose(f, spec)
    np.testing.assert_allclose(table["t"], t - t[0], atol=1e-9)
    np.testing.assert_allclose(table[["B.x", "B.y", "B.z"]], pos, atol=1e-9)
    np.testing.assert_allclose(table[["B.roll", "B.pitch", "B.yaw"]], rpy, atol=1e-9)
    q = table[["B.qw", "B.qx", "B.qy", "B.qz"]].to_numpy()
    np.testing.assert_allclose(rpy_from_quat(q), rpy, atol=1e-9)


def test_blank_and_zero_rows_are_lost(tmp_path):
    t, pos, rpy = sample(50)
    q = quat_from_rpy(*rpy.T)
    df = pd.DataFrame({"t": t, "A.x": pos[:, 0], "A.y": pos[:, 1], "A.z": pos[:, 2],
                       "A.qw": q[:, 0], "A.qx": q[:, 1], "A.qy": q[:, 2], "A.qz": q[:, 3]})
    df.loc[5, "A.x"] = np.nan
    df.loc[9, ["A.x", "A.y", "A.z", "A.qw", "A.qx", "A.qy", "A.qz"]] = 0.0
    f = tmp_path / "l.csv"
    df.to_csv(f, index=False)
    table = read_csv_pose(f, CsvPoseSpec.from_mapping({"time_column": "t"}, {"A": "A"}))
    assert table.loc[[5, 9], "A.x"].isna().all() and table["A.x"].notna().sum() == 48
    assert table.attrs["metadata"]["bodies"]["A"]["lost"] == 2


@pytest.mark.parametrize("table, message", [
    ({"time_column": "t", "units": "mm"}, r"unknown key runs\.r\.csv\.units"),
    ({}, r"missing key runs\.r\.csv\.time_column"),
    ({"time_column": "t", "position_unit": "cm"}, r"runs\.r\.csv\.position_unit: must be one "
                                                  r"of m, mm, got 'cm'"),
    ({"time_column": "t", "rotation": "euler_xyz"}, r"rotation: must be one of quaternion"),
    ({"time_column": "t", "columns": {"C.x": "c"}}, r"columns\.C\.x: no body 'C'"),
    ({"time_column": "t", "columns": {"A.roll": "c"}}, r"columns\.A\.roll: unknown channel "
                                                       r"'roll' for rotation = 'quaternion'"),
    ({"time_column": 3}, r"time_column: expected a string, got int"),
    ({"time_column": "t", "delimiter": ";;"}, r"delimiter: must be one character"),
    ({"time_column": "t", "min_repeats": -1}, r"min_repeats: must be an integer >= 0"),
])
def test_spec_errors_name_the_key(table, message):
    with pytest.raises(ManifestError, match=message):
        CsvPoseSpec.from_mapping(table, {"A": "A"}, where="runs.r.csv", manifest="c.toml")


def test_missing_columns_and_non_numeric(tmp_path):
    f = tmp_path / "bad.csv"
    f.write_text("t,A.x,A.y,A.z,A.qw,A.qx,A.qy\n0,1,2,3,1,0,0\n")
    spec = CsvPoseSpec.from_mapping({"time_column": "t"}, {"A": "A"})
    with pytest.raises(IngestError, match=r"missing column\(s\) A\.qz"):
        read_csv_pose(f, spec)
    f.write_text("t,A.x,A.y,A.z,A.qw,A.qx,A.qy,A.qz\n0,1,2,3,1,0,0,0\n0.1,1,x2,3,1,0,0,0\n")
    with pytest.raises(IngestError, match=r"column 'A\.y' has non-numeric value 'x2' on line 3"):
        read_csv_pose(f, spec)
    f.write_text("")
    with pytest.raises(IngestError, match="empty file"):
        read_csv_pose(f, spec)


def test_all_nan_body(tmp_path):
    f = tmp_path / "nan.csv"
    f.write_text("t,A.x,A.y,A.z,A.qw,A.qx,A.qy,A.qz\n0,,,,,,,\n0.1,,,,,,,\n")
    with pytest.raises(IngestError, match="body A has no valid samples"):
        read_csv_pose(f, CsvPoseSpec.from_mapping({"time_column": "t"}, {"A": "A"}))
