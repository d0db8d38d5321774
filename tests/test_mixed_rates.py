"""Mixed rates in one pose table: /odom (27.8 Hz) and /amcl_pose (1.67 Hz) of a wheeled
robot, rebuilt as a small bag. One time column; the grid and each body's native rate are
stated; the slow body is bridged over max(max_gap_s, two of its periods) only; a campaign-wide
cutoff it cannot carry is lowered for it with a note, a run's own cutoff is an error."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pipeline.cli import main
from pipeline.core.errors import FilterError
from pipeline.filter.filtering import (
    LOWERED_CUTOFF_FRACTION,
    FilterParams,
    filter_pose_table,
)
from pipeline.ingest.bag_write import PoseStream, pose_message, typestore_for, write_bag
from pipeline.ingest.bags import read_poses

T0 = 1_700_000_000_000_000_000  # ns
ODOM_NS = 36_000_000  # 27.78 Hz
AMCL_NS = 600_000_000  # 1.667 Hz
OMEGA = 2 * np.pi / 20.0  # the robot drives a circle of 20 s period, rad/s
GAP = (40.0, 43.0)  # amcl publishes nothing in this window, s


def circle(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    pos = np.column_stack([np.cos(OMEGA * t), np.sin(OMEGA * t), np.zeros_like(t)])
    yaw = OMEGA * t + np.pi / 2
    q = np.column_stack([np.cos(yaw / 2), np.zeros_like(t), np.zeros_like(t), np.sin(yaw / 2)])
    return pos, q


def amcl_times(duration_s: float) -> np.ndarray:
    t = np.arange(0.0, duration_s, AMCL_NS / 1e9)
    return t[(t < GAP[0]) | (t > GAP[1])]


def robot_bag(tmp_path: Path, with_odom: bool = True, duration_s: float = 81.0) -> Path:
    """An mcap with /odom (Odometry) and /amcl_pose (PoseWithCovarianceStamped)."""
    kind = "mcap"
    ta = amcl_times(duration_s)
    amcl = PoseStream("/amcl_pose", T0 + np.round(ta * 1e9).astype(np.int64), *circle(ta),
                      frame_id="map")
    store = typestore_for(kind)
    msgtype = "geometry_msgs/msg/PoseWithCovarianceStamped"
    extra = {"/amcl_pose": (msgtype, [(int(amcl.stamp_ns[i]),
                                       pose_message(store, msgtype, amcl, i, kind))
                                      for i in range(len(ta))])}
    streams = []
    if with_odom:
        to = np.arange(0, int(duration_s * 1e9 / ODOM_NS)) * ODOM_NS / 1e9
        streams = [PoseStream("/odom", T0 + np.round(to * 1e9).astype(np.int64), *circle(to),
                              frame_id="odom", child_frame_id="base_link")]
    return write_bag(tmp_path / "robot", kind, streams, "nav_msgs/msg/Odometry", extra=extra)


def test_odom_and_amcl_in_one_table(tmp_path: Path) -> None:
    table = read_poses(robot_bag(tmp_path), {"odom": "/odom", "amcl": "/amcl_pose"})
    meta = table.attrs["metadata"]
    assert meta["bodies"]["amcl"]["rate_hz"] == pytest.approx(1 / 0.6)
    assert meta["bodies"]["odom"]["rate_hz"] == pytest.approx(1 / 0.036)
    assert meta["time_column"]["fastest_body"] == "odom"
    assert meta["time_column"]["slower_bodies"] == ["amcl"]
    n_amcl = len(amcl_times(81.0))
    assert table["amcl.x"].notna().sum() == n_amcl == 130  # 135 in 81 s, 5 in the gap

    out = filter_pose_table(table, FilterParams("mocap", 5.0, max_gap_s=0.2))
    rep = out.attrs["metadata"]["filter"]
    assert rep["fs_hz"] == pytest.approx(1 / 0.036)
    assert rep["grid"]["source"] == "the fastest body's nominal rate (odom)"
    assert rep["grid"]["upsampled_bodies"] == ["amcl"]
    amcl, odom = rep["groups"]["amcl"], rep["groups"]["odom"]
    assert amcl["rate_hz"] == pytest.approx(1 / 0.6)
    assert amcl["bridge_limit_s"] == pytest.approx(1.2)  # two of its periods > max_gap_s
    assert odom["bridge_limit_s"] == 0.2
    # its 0.6 s spacing is bridged (within 1.2 s), the 3.6 s silence is split
    assert (amcl["long_gaps"], amcl["segments"], amcl["interpolated_gaps"]) == (1, 2, 0)
    gap = amcl["long_gap_list"][0]
    assert gap["start"] == pytest.approx(39.6) and gap["end"] == pytest.approx(43.2)
    inside = out["t"].between(39.7, 43.1)
    assert out.loc[inside, "amcl.x"].isna().all() and out.loc[inside, "odom.x"].notna().all()
    # the default 5 Hz cutoff is above its 0.83 Hz Nyquist: lowered, with a note
    assert amcl["cutoff_hz"] == pytest.approx(LOWERED_CUTOFF_FRACTION / 0.6)
    assert "0.8333 Hz" in amcl["cutoff_note"] and "0.6667 Hz" in amcl["cutoff_note"]
    assert odom["cutoff_hz"] == 5.0 and "cutoff_note" not in odom
    # and the upsampled body follows the circle it sampled (settled parts of its segments)
    for seg in amcl["segment_list"]:
        ok = out["t"].between(seg["settled_start"], seg["settled_end"])
        pos, _ = circle(out.loc[ok, "t"].to_numpy())
        np.testing.assert_allclose(out.loc[ok, ["amcl.x", "amcl.y"]].to_numpy(), pos[:, :2],
                                   atol=5e-3)  # linear between 0.6 s samples: ~(0.6 w)^2/8
        assert ok.sum() > 100


def test_amcl_alone(tmp_path: Path) -> None:
    """Alone, its 1.67 Hz is the grid; a default cutoff is lowered, an explicit one refused."""
    table = read_poses(robot_bag(tmp_path, with_odom=False), {"amcl": "/amcl_pose"})
    out = filter_pose_table(table, FilterParams("mocap", 5.0))
    rep = out.attrs["metadata"]["filter"]
    assert rep["fs_hz"] == pytest.approx(1 / 0.6)
    assert rep["grid"]["source"] == "the stream's nominal rate"
    assert rep["groups"]["amcl"]["cutoff_hz"] == pytest.approx(0.4 / 0.6)
    with pytest.raises(FilterError) as info:
        filter_pose_table(table, FilterParams("mocap", 5.0, cutoff_origin="run"))
    assert info.value.key == "cutoff_hz"
    assert info.value.message.startswith("above the Nyquist frequency (0.833333 Hz)")
    with pytest.raises(FilterError):  # a campaign-wide cutoff its only body cannot carry
        filter_pose_table(table, FilterParams("mocap", 5.0, cutoff_origin="campaign"))
    both = read_poses(robot_bag(tmp_path / "b"), {"odom": "/odom", "amcl": "/amcl_pose"})
    with pytest.raises(FilterError) as info:
        filter_pose_table(both, FilterParams("mocap", 5.0, cutoff_origin="run"))
    assert info.value.message.startswith("body amcl (1.66667 Hz, slower than the 27.7778 Hz "
                                         "grid): above the Nyquist frequency (0.833333 Hz)")
    campaign = filter_pose_table(both, FilterParams("mocap", 5.0, cutoff_origin="campaign"))
    note = campaign.attrs["metadata"]["filter"]["groups"]["amcl"]["cutoff_note"]
    assert note.startswith("the campaign-wide cutoff 5 Hz is at or above the Nyquist")


MANIFEST = """
{campaign}
[runs.drive]
kind = "hydrostatic"
files = ["robot"]
scenario = "s.toml"
bodies = {bodies}
{run}
"""
ALONE = '{ amcl = "/amcl_pose" }'
BOTH = '{ odom = "/odom", amcl = "/amcl_pose" }'
CAMPAIGN = "[filter]\nmocap_cutoff_hz = 5.0"
RUN = "[runs.drive.filter]\nmocap_cutoff_hz = 5.0"
NYQUIST = "above the Nyquist frequency (0.833333 Hz) of the 1.66667 Hz stream"


@pytest.mark.parametrize(("bodies", "campaign", "run", "error"), [
    (ALONE, "", "", None),  # the built-in default cutoff: lowered for any body
    (BOTH, CAMPAIGN, "", None),  # campaign-wide: lowered for the body slower than the grid
    (ALONE, CAMPAIGN, "", f"filter.mocap_cutoff_hz = 5.0: {NYQUIST}"),  # ... not the fastest
    (BOTH, "", RUN, "runs.drive.filter.mocap_cutoff_hz = 5.0: body amcl (1.66667 Hz, slower "
                    f"than the 27.7778 Hz grid): {NYQUIST}"),  # the run's own: an error
])
def test_filter_run_cutoff_origin(tmp_path: Path, capsys, monkeypatch, bodies: str,
                                  campaign: str, run: str, error: str | None) -> None:
    monkeypatch.delenv("MAKEFLAGS", raising=False)
    robot_bag(tmp_path, with_odom=bodies == BOTH)
    (tmp_path / "s.toml").write_text("")
    manifest = tmp_path / "campaign.toml"
    manifest.write_text(MANIFEST.format(campaign=campaign, run=run, bodies=bodies))
    raw, filtered = tmp_path / "mocap.parquet", tmp_path / "filtered.parquet"
    assert main(["ingest-run", str(manifest), "drive", "--stream", "mocap",
                 "--out", str(raw)]) == 0
    line = capsys.readouterr().err.strip()
    # lost 5: its 3.6 s silence holds 5 of its own 0.6 s samples (the odom rows are none)
    assert line.startswith(f"ingest {raw}: ") and "amcl 1.667 Hz, lost 5, held 0, gaps 1" in line
    got = main(["filter-run", str(manifest), "drive", "--stream", "mocap", "--in", str(raw),
                "--out", str(filtered)])
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    if error:
        assert got == 2 and err[0].startswith(f"error: {manifest}: {error}")
        assert not filtered.exists()
    else:
        assert got == 0 and err[0].startswith(f"filter {filtered}: ")
        assert "amcl 1.667 Hz, lost 5, held 0, gaps 1 split / 0 bridged, 2 segments, " \
               "cutoff lowered to 0.6667 Hz" in err[0]
