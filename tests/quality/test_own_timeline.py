"""Each body's losses on its own timeline, in a run whose bodies have different rates.

A generated ROS1 bag: a 250 Hz body over the whole run, a 1.7 Hz pose topic and an 8 Hz
SLAM track that starts late and ends early, each with a few genuinely dropped messages (and
the fast one with a few messages without a pose). The lost counts of the ingest line, the
pose table's metadata, quality.json (per body and its ``counts``) and the page are the real
drops; the rows the faster body adds are none of the slower bodies' samples, and the SLAM
track's end is "ends at", not lost. The real multi-rate bag of tests/data (50 Hz Vicon
beside 200 Hz odometry, nothing dropped) loses nothing.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pipeline.cli import main
from pipeline.core.io import read_table
from pipeline.core.timeline import own_timeline
from pipeline.filter.filtering import FilterParams, filter_pose_table
from pipeline.ingest.bag_write import PoseStream, write_bag
from pipeline.ingest.bags import read_poses
from pipeline.quality.document import run_quality
from pipeline.report.quality import body_table, campaign_table, intervals_table

DATA = Path(__file__).resolve().parents[1] / "data"
T0 = 1_700_000_000_000_000_000  # ns
RUN_S = 20.0
# body -> (rate Hz, first and last stamp s, indices of its dropped messages)
BODIES = {
    "fast": (250.0, 0.0, RUN_S, (1200, 1201, 1202, 1203, 1204, 3000, 4100)),
    "pose": (1.7, 0.0, RUN_S, (10, 20)),
    "slam": (8.0, 2.0, 12.0, (30, 31, 50)),
}
FAST_NAN = (2500, 2501, 2502)  # messages of the fast body carrying NaN (no pose)


def _stream(name: str, seed: int) -> PoseStream:
    rate, start, end, dropped = BODIES[name]
    rng = np.random.default_rng(seed)
    t = start + np.arange(round((end - start) * rate) + 1) / rate
    t += rng.normal(0, 0.02 / rate, t.size)  # stamp jitter, 2 % of a period
    keep = np.setdiff1d(np.arange(t.size), dropped)
    t = t[keep]
    pos = np.column_stack([np.sin(0.7 * t), np.cos(0.4 * t), 0.1 * t]) + 1.0
    yaw = 0.3 * np.sin(0.5 * t)
    q = np.column_stack([np.cos(yaw / 2), 0 * t, 0 * t, np.sin(yaw / 2)])
    if name == "fast":
        pos[np.searchsorted(keep, FAST_NAN)] = np.nan
    return PoseStream(f"/{name}/pose", T0 + np.round(t * 1e9).astype(np.int64), pos, q)


@pytest.fixture(scope="module")
def bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    # seeds 2301-2303 are used nowhere else
    streams = [_stream(name, 2301 + i) for i, name in enumerate(BODIES)]
    return write_bag(tmp_path_factory.mktemp("multirate") / "run.bag", "ros1", streams)


def _real_lost(name: str) -> int:
    return len(BODIES[name][3]) + (len(FAST_NAN) if name == "fast" else 0)


def test_own_timeline_counts_what_the_stamps_imply_missing():
    rng = np.random.default_rng(2304)  # used nowhere else
    t = np.arange(100) / 8.0 + rng.normal(0, 0.002, 100)
    gone = [10, 11, 12, 60]
    t = np.delete(t, gone)
    bad = np.zeros(t.size, dtype=bool)
    bad[[30, 31]] = True  # recorded without a pose
    own = own_timeline(t, bad)
    assert own.period_s == pytest.approx(1 / 8.0, rel=0.02)
    assert (own.missing, own.invalid, own.lost, own.runs) == (4, 2, 6, 3)
    assert [r.samples for r in own.longest] == [3, 2, 1]
    assert own.longest[0].start_s == pytest.approx(10 / 8.0, abs=0.01)
    assert own.longest[0].end_s == pytest.approx(12 / 8.0, abs=0.01)
    # a recording that starts late and ends early loses nothing there
    assert (own.start_s, own.end_s) == (t[0], t[-1])


def test_multi_rate_run_reports_each_bodys_own_losses(bag: Path, tmp_path: Path, capsys):
    out = tmp_path / "mocap.parquet"
    args = ["ingest", "mocap", str(bag), "--out", str(out)]
    for name in BODIES:
        args += ["--body", f"{name}=/{name}/pose"]
    assert main(args) == 0
    line = capsys.readouterr().err.strip().splitlines()[-1]
    raw = read_table(out)
    meta = raw.attrs["metadata"]["bodies"]
    said = {part.split(" ", 1)[0]: part for part in line.split("; ")[1:]}
    for name in BODIES:
        assert f", lost {_real_lost(name)}, held 0, " in said[name]
    assert said["slam"].endswith(f", starts at {meta['slam']['start_s']:.2f} s, ends at "
                                 f"{meta['slam']['end_s']:.2f} s")
    assert "starts at" not in said["fast"] + said["pose"]
    assert "ends at" not in said["fast"] + said["pose"]
    filt = filter_pose_table(raw, FilterParams("mocap", cutoff_hz=0.5, max_gap_s=0.2))
    doc = run_quality(raw, filt, list(BODIES), "multirate")
    for name, (rate, start, end, dropped) in BODIES.items():
        q = doc["bodies"][name]
        real = _real_lost(name)
        assert meta[name]["lost"] == q["counts"]["lost"] == q["lost"] == real
        assert q["samples"] == round((end - start) * rate) + 1 - len(dropped)
        assert sum(iv["samples"] for iv in q["lost_intervals"]) == real
        assert q["rate_hz"] == pytest.approx(rate, rel=0.01)
        assert q["start_s"] == pytest.approx(start, abs=0.05 / rate)
        assert q["end_s"] == pytest.approx(end, abs=0.05 / rate)
    # the rows the fast body adds are most of the table: none of them is a loss of the others
    assert len(raw) > 10 * doc["bodies"]["slam"]["samples"]
    fast = doc["bodies"]["fast"]
    assert [iv["samples"] for iv in fast["lost_intervals"]] == [5, 3, 1, 1]
    assert fast["lost_intervals"][0]["start_s"] == pytest.approx(1200 / 250.0, abs=1e-3)
    slam = doc["bodies"]["slam"]
    assert [iv["samples"] for iv in slam["lost_intervals"]] == [2, 1]

    table = body_table(doc, "quality.json")
    notes = [n for n in table.notes if n.startswith("slam:")]
    first = min(q["start_s"] for q in doc["bodies"].values())
    last = max(q["end_s"] for q in doc["bodies"].values())
    assert notes == [f"slam: the recording starts at {slam['start_s']:.3f} s and ends at "
                     f"{slam['end_s']:.3f} s (the run spans {first:.3f} to {last:.3f} s); "
                     "not lost."]
    assert not any(n.startswith(("fast:", "pose:")) for n in table.notes)
    lost_col = [c.key for c in table.columns].index("lost")
    assert [r[lost_col] for r in table.rows] == [_real_lost(n) for n in BODIES]
    spans = intervals_table(doc, "quality.json")
    assert spans is not None
    assert sum(r[3] for r in spans.rows) == sum(_real_lost(n) for n in BODIES)
    assert all(r[2] <= 12.0 for r in spans.rows if r[0] == "slam")  # nothing after its end
    camp = campaign_table({"multirate": doc})
    assert camp is not None and any(n.startswith("multirate, slam: the recording starts at")
                                    for n in camp.notes)


def test_real_multi_rate_bag_loses_nothing():
    path = DATA / "vicon_transformstamped.bag"
    raw = read_poses(path, {"vicon": "/vicon/t265_tracker/t265_tracker",
                            "odom": "/camera/odom/sample"})
    meta = raw.attrs["metadata"]["bodies"]
    filt = filter_pose_table(raw, FilterParams("mocap", cutoff_hz=5.0, max_gap_s=0.2))
    doc = run_quality(raw, filt, ["vicon", "odom"], "vicon")
    for name in ("vicon", "odom"):
        q = doc["bodies"][name]
        assert q["lost"] == q["counts"]["lost"] == meta[name]["lost"]
        assert q["samples"] == meta[name]["samples"]
    # the table has a row for every sample of either body: the slower one's share of them
    # would be counted lost if its losses were read from the table's rows
    assert len(raw) > doc["bodies"]["vicon"]["samples"] + 100
    assert doc["bodies"]["vicon"]["lost"] < 3 and doc["bodies"]["odom"]["lost"] < 3


def test_multi_rate_csv_blank_cells_are_no_samples(tmp_path: Path):
    """A plain CSV of a 100 Hz body and a 2 Hz one: the slow body's cells are blank between
    its samples (none of them lost); one row of it is blank where a sample was dropped, and
    the fast body has one blank row (dropped) and one all-zero pose (recorded, no pose)."""
    import pandas as pd

    from pipeline.core.settings_csv import CsvPoseSpec
    from pipeline.ingest.csvpose import read_csv_pose
    from pipeline.ingest.inspect import inspect_file

    t = np.arange(1000) / 100.0  # 10 s at 100 Hz
    cols: dict[str, np.ndarray] = {"t": t}
    for body in ("F", "S"):
        for i, a in enumerate("xyz"):
            cols[f"{body}.{a}"] = np.sin(0.3 * t + i) + 2.0
        cols[f"{body}.qw"], cols[f"{body}.qx"] = np.cos(0.1 * t), np.sin(0.1 * t)
        cols[f"{body}.qy"] = cols[f"{body}.qz"] = 0 * t
    df = pd.DataFrame(cols)
    slow = [c for c in df.columns if c.startswith("S.")]
    fast = [c for c in df.columns if c.startswith("F.")]
    not_slow = np.ones(len(df), dtype=bool)
    not_slow[::50] = False
    not_slow[300] = True  # its sample at 3.0 s was dropped
    df.loc[not_slow, slow] = np.nan
    df.loc[500, fast] = np.nan  # dropped
    df.loc[600, fast] = 0.0  # recorded without a pose
    f = tmp_path / "two.csv"
    df.to_csv(f, index=False)
    table = read_csv_pose(f, CsvPoseSpec.from_mapping({"time_column": "t"},
                                                      {"F": "F", "S": "S"}))
    meta = table.attrs["metadata"]["bodies"]
    assert (meta["S"]["samples"], meta["S"]["lost"], meta["S"]["lost_missing"]) == (19, 1, 1)
    assert meta["S"]["lost_intervals"][0]["start_s"] == pytest.approx(3.0)
    assert (meta["F"]["lost_invalid"], meta["F"]["lost_missing"], meta["F"]["lost"]) == (1, 1, 2)
    lost = {s.name: s.lost for s in inspect_file(f).streams}
    assert lost == {"F": 1, "S": 1}  # inspect reads the x column only: the zeros are valid
