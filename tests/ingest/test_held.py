"""Held samples (frozen repeats) by source kind: a robot at rest keeps its samples, a mocap
stream that holds its last pose has the copies dropped and counted as held, not lost."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pipeline.core.errors import ManifestError
from pipeline.core.manifest import load_campaign
from pipeline.filter.filtering import FilterParams, filter_pose_table
from pipeline.ingest.bag_write import PoseStream, write_bag
from pipeline.ingest.bags import read_poses
from pipeline.ingest.held import HeldRule, held_rule

T0 = 1_700_000_000_000_000_000  # ns


def at_rest_then_moving(n: int, rest: int, period_ns: int, child: str = "base_link",
                        topic: str = "/odom") -> PoseStream:
    """A robot standing still for ``rest`` samples (its pose repeats exactly, as wheel
    odometry does), then driving along x at 0.4 m/s."""
    stamp = T0 + np.arange(n, dtype=np.int64) * period_ns
    t = (stamp - T0) / 1e9
    x = np.where(np.arange(n) < rest, 1.0, 1.0 + 0.4 * (t - t[rest - 1]))
    pos = np.column_stack([x, np.full(n, 2.0), np.zeros(n)])
    q = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
    return PoseStream(topic, stamp, pos, q, frame_id="odom", child_frame_id=child)


@pytest.mark.parametrize(("msgtype", "body"), [("nav_msgs/msg/Odometry", "/odom"),
                                               ("tf2_msgs/msg/TFMessage", "/odom#base_link")])
def test_robot_at_rest_keeps_its_samples(tmp_path: Path, msgtype: str, body: str) -> None:
    """Odometry and tf of a robot at rest: 200 repeats of the pose are measurements."""
    bag = write_bag(tmp_path / "rest", "mcap", [at_rest_then_moving(600, 201, 36_000_000)],
                    msgtype)
    table = read_poses(bag, {"R": body})
    info = table.attrs["metadata"]["bodies"]["R"]
    assert (info["samples"], info["valid"], info["lost"], info["held"]) == (600, 600, 0, 0)
    assert info["frozen_repeats"] == {"policy": "keep", "reason": f"default for {msgtype}",
                                      "min_repeats": 3, "found": 200, "dropped_as_held": 0,
                                      "kept": 200}
    assert info["rate_hz"] == pytest.approx(1 / 0.036)
    # the filter keeps them too: one segment, no gap, the rest pose held exactly
    out = filter_pose_table(table, FilterParams("mocap", 5.0))
    rep = out.attrs["metadata"]["filter"]["groups"]["R"]
    assert (rep["segments"], rep["long_gaps"], rep["interpolated_gaps"]) == (1, 0, 0)
    assert rep["invalid_by_cause"]["held"] == 0
    assert rep["frozen_repeats"] == "kept (ingest policy)"
    still = out["t"].between(1.0, 5.0)  # settled, inside the rest (motion from 7.2 s)
    np.testing.assert_allclose(out.loc[still, "R.x"], 1.0, atol=1e-9)
    # the old behaviour (repeats dropped) would cut the rest out as a 7 s gap
    dropped = read_poses(bag, {"R": body}, frozen="drop")
    assert dropped.attrs["metadata"]["bodies"]["R"]["held"] == 200


def test_mocap_hold_is_held_not_lost_and_out_of_the_signal(tmp_path: Path) -> None:
    """A 100 Hz mocap PoseStamped stream holding its last pose for 12 samples (a lost body
    the driver repeats): the copies are held, the filtered signal bridges them from the real
    updates (a ramp passes the filters exactly), the held value never appears."""
    n, period = 1000, 10_000_000
    stamp = T0 + np.arange(n, dtype=np.int64) * period
    t = np.arange(n) * 0.01
    pos = np.column_stack([0.3 * t, np.zeros(n), np.full(n, -0.5)])
    pos[400:412] = pos[399]  # held: the driver writes the last pose again
    pos[700:703] = np.nan  # lost
    q = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
    bag = write_bag(tmp_path / "mocap", "sqlite3", [PoseStream("/mocap/A", stamp, pos, q)])
    table = read_poses(bag, {"A": "/mocap/A"})
    info = table.attrs["metadata"]["bodies"]["A"]
    assert (info["lost"], info["held"]) == (3, 12)
    assert info["frozen_repeats"]["reason"] == "default for geometry_msgs/msg/PoseStamped"
    assert table.loc[400:411, "A.x"].isna().all()
    out = filter_pose_table(table, FilterParams("mocap", 5.0))
    rep = out.attrs["metadata"]["filter"]["groups"]["A"]
    assert rep["interpolated_gaps"] == 2 and rep["long_gaps"] == 0
    held_rows = out["t"].between(4.0 - 1e-9, 4.11 + 1e-9)
    np.testing.assert_allclose(out.loc[held_rows, "A.x"], 0.3 * out.loc[held_rows, "t"],
                               atol=1e-6)  # the ramp, not the held 0.3 x 3.99
    assert np.abs(out.loc[held_rows, "A.x"] - pos[399, 0]).max() > 0.03
    # kept on request (per body): the copies are then part of the signal
    kept = read_poses(bag, {"A": "/mocap/A"}, frozen={"A": "keep"})
    assert kept.attrs["metadata"]["bodies"]["A"]["held"] == 0
    assert kept.attrs["metadata"]["bodies"]["A"]["frozen_repeats"]["kept"] == 12


def test_held_rule_by_kind_and_choice() -> None:
    assert held_rule(None, "A", "geometry_msgs/msg/TransformStamped").drop
    assert not held_rule(None, "A", "geometry_msgs/msg/PoseWithCovarianceStamped").drop
    assert held_rule(None, "A", "motive").policy == "drop"  # any export: drop
    assert held_rule("keep", "A", "qtm", "runs.r.frozen_repeats") == HeldRule(
        "keep", "runs.r.frozen_repeats")
    assert held_rule({"B": "drop"}, "B", "nav_msgs/msg/Odometry", "w") == HeldRule("drop", "w.B")
    assert held_rule({"B": "drop"}, "A", "nav_msgs/msg/Odometry").policy == "keep"
    with pytest.raises(ValueError, match="drop, keep"):
        HeldRule("maybe")


MANIFEST = """
[runs.rest]
kind = "hydrostatic"
files = ["rest.csv"]
scenario = "s.toml"
bodies = {{ A = "a", B = "b" }}
{line}
"""


@pytest.mark.parametrize(("line", "want"), [
    ("", None), ('frozen_repeats = "keep"', "keep"),
    ('frozen_repeats = { A = "keep" }', {"A": "keep"}),
])
def test_manifest_key(tmp_path: Path, line: str, want: object) -> None:
    (tmp_path / "rest.csv").write_text("t\n0\n")
    (tmp_path / "s.toml").write_text("")
    (tmp_path / "campaign.toml").write_text(MANIFEST.format(line=line))
    assert load_campaign(tmp_path).run("rest").frozen_repeats == want


@pytest.mark.parametrize(("line", "message"), [
    ('frozen_repeats = "hold"', "runs.rest.frozen_repeats: must be one of drop, keep"),
    ('frozen_repeats = { C = "keep" }', "runs.rest.frozen_repeats.C: not one of the run's "
                                        "bodies (A, B)"),
    ('frozen_repeats = { A = true }', "runs.rest.frozen_repeats.A: must be one of drop, keep"),
    ("frozen_repeats = 3", "runs.rest.frozen_repeats: expected"),
])
def test_manifest_key_errors(tmp_path: Path, line: str, message: str) -> None:
    (tmp_path / "rest.csv").write_text("t\n0\n")
    (tmp_path / "s.toml").write_text("")
    (tmp_path / "campaign.toml").write_text(MANIFEST.format(line=line))
    with pytest.raises(ManifestError, match=message.replace("(", r"\(").replace(")", r"\)")):
        load_campaign(tmp_path)


def test_filter_follows_the_ingest_threshold() -> None:
    """The filter searches with the ingest's own threshold (here 5) and not at all where
    the ingest kept the repeats; a table without that record gets the filter's (3)."""
    import pandas as pd

    n = 400
    t = np.arange(n) * 0.01
    x = 0.1 * t
    x[200:204] = x[199]  # four copies: held at a threshold of 3 (or 2), not at 5
    table = pd.DataFrame({"t": t, "A.x": x, "A.y": 0.0, "A.z": 0.0, "A.qw": 1.0, "A.qx": 0.0,
                          "A.qy": 0.0, "A.qz": 0.0})

    def held(rule: dict | None) -> int:
        table.attrs["metadata"] = {} if rule is None else {"bodies": {"A": {
            "frozen_repeats": rule}}}
        out = filter_pose_table(table, FilterParams("mocap", 5.0))
        return out.attrs["metadata"]["filter"]["groups"]["A"]["invalid_by_cause"]["held"]

    assert held(None) == 4
    assert held({"policy": "drop", "min_repeats": 5}) == 0
    assert held({"policy": "drop", "min_repeats": 2}) == 4
    assert held({"policy": "keep", "min_repeats": 3}) == 0


@pytest.mark.parametrize(("line", "held", "reason"), [
    ("", 6, "default for csv"),
    ('frozen_repeats = "keep"', 0, "runs.rest.frozen_repeats"),
    ('frozen_repeats = { B = "keep" }', 6, "default for csv"),
    ('frozen_repeats = { A = "keep" }', 0, "runs.rest.frozen_repeats.A"),
])
def test_ingest_run_takes_the_manifest_key(tmp_path: Path, monkeypatch, line: str, held: int,
                                           reason: str) -> None:
    from pipeline.cli import main
    from pipeline.core.io import read_table

    monkeypatch.setenv("MAKEFLAGS", "s")
    rows = ["t,a.x,a.y,a.z,a.qw,a.qx,a.qy,a.qz,b.x,b.y,b.z,b.qw,b.qx,b.qy,b.qz"]
    for i in range(100):
        x = 0.01 * min(i, 40) if i < 47 else 0.01 * i  # rows 41..46 repeat row 40
        rows.append(f"{i / 100:.2f},{x},0,0,1,0,0,0,{i / 50},1,0,1,0,0,0")
    (tmp_path / "rest.csv").write_text("\n".join(rows) + "\n")
    (tmp_path / "s.toml").write_text("")
    (tmp_path / "campaign.toml").write_text(MANIFEST.format(line=line))
    out = tmp_path / "mocap.parquet"
    assert main(["ingest-run", str(tmp_path / "campaign.toml"), "rest", "--stream", "mocap",
                 "--out", str(out)]) == 0
    info = read_table(out).attrs["metadata"]["bodies"]["A"]
    assert (info["held"], info["lost"], info["frozen_repeats"]["found"]) == (held, 0, 6)
    assert info["frozen_repeats"]["reason"] == reason
