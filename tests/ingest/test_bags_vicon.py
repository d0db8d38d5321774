"""The real Vicon recording (tests/data/vicon_transformstamped.bag, see tests/data/README.md)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader

from pipeline.ingest.bags import list_topics, read_poses

BAG = Path(__file__).resolve().parent.parent / "data" / "vicon_transformstamped.bag"
VICON = "/vicon/t265_tracker/t265_tracker"
ODOM = "/camera/odom/sample"
BAG_START_NS = 1594684035849288055  # first record time of the bag


def rosbags_reference(topic: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(header stamps ns, record times ns, positions, quaternions wxyz) via rosbags."""
    with AnyReader([BAG]) as reader:
        conns = [c for c in reader.connections if c.topic == topic]
        rows = []
        for conn, rec, raw in reader.messages(connections=conns):
            m = reader.deserialize(raw, conn.msgtype)
            if hasattr(m, "transform"):
                p, q = m.transform.translation, m.transform.rotation
            else:
                p, q = m.pose.pose.position, m.pose.pose.orientation
            stamp = m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
            rows.append((stamp, rec, p.x, p.y, p.z, q.w, q.x, q.y, q.z))
    arr = np.array(rows, dtype=object)
    return (arr[:, 0].astype(np.int64), arr[:, 1].astype(np.int64),
            arr[:, 2:5].astype(np.float64), arr[:, 5:9].astype(np.float64))  # fmt: skip


def test_topics() -> None:
    assert list_topics(BAG) == {
        "/camera/accel/sample": "sensor_msgs/msg/Imu",
        "/camera/gyro/sample": "sensor_msgs/msg/Imu",
        ODOM: "nav_msgs/msg/Odometry",
        VICON: "geometry_msgs/msg/TransformStamped",
    }


def test_vicon_matches_rosbags_and_starts_before_the_bag() -> None:
    df = read_poses(BAG, {"T": VICON})
    stamp, _, pos, quat = rosbags_reference(VICON)
    meta = df.attrs["metadata"]
    assert meta["bodies"]["T"]["samples"] == 57
    assert meta["bodies"]["T"]["frame_ids"] == ["/world"]
    assert meta["bodies"]["T"]["decoder"] == "bulk"
    # header stamps of the first Vicon messages precede the bag's own start
    assert meta["absolute_start_ns"] == 1594684035573823800 == int(stamp.min())
    assert meta["absolute_start_ns"] < BAG_START_NS
    np.testing.assert_array_equal(df["t"].to_numpy(), (stamp - stamp.min()) / 1e9)
    np.testing.assert_array_equal(df[["T.x", "T.y", "T.z"]].to_numpy(), pos)
    np.testing.assert_array_equal(df[["T.qw", "T.qx", "T.qy", "T.qz"]].to_numpy(), quat)
    # 50 Hz Vicon
    assert np.median(np.diff(df["t"])) == pytest.approx(0.02, abs=5e-4)
    assert np.all(np.linalg.norm(quat, axis=1) == pytest.approx(1.0, abs=1e-6))


def test_vicon_record_time() -> None:
    df = read_poses(BAG, {"T": VICON}, time_source="record")
    _, rec, pos, _ = rosbags_reference(VICON)
    assert df.attrs["metadata"]["absolute_start_ns"] == int(rec.min()) >= BAG_START_NS
    np.testing.assert_array_equal(df[["T.x", "T.y", "T.z"]].to_numpy(), pos)


def test_vicon_and_odometry_together() -> None:
    df = read_poses(BAG, {"T": VICON, "O": ODOM})
    meta = df.attrs["metadata"]
    assert meta["bodies"]["O"]["samples"] == 228
    assert meta["bodies"]["O"]["frame_ids"] == ["camera_odom_frame"]
    ostamp, _, opos, _ = rosbags_reference(ODOM)
    vstamp, _, _, _ = rosbags_reference(VICON)
    assert meta["absolute_start_ns"] == min(int(ostamp.min()), int(vstamp.min()))
    assert df["O.x"].notna().sum() == 228
    assert df["T.x"].notna().sum() == 57
    got = df.loc[df["O.x"].notna(), ["O.x", "O.y", "O.z"]].to_numpy()
    np.testing.assert_array_equal(got, opos)
    # the two streams are not synchronised: rows joined only within a quarter of 5 ms
    assert 228 <= df.shape[0] <= 228 + 57
    assert np.all(np.diff(df["t"].to_numpy()) > 0)


def test_odometry_child_frame_selection() -> None:
    df = read_poses(BAG, {"O": f"{ODOM}#camera_pose_frame"})
    assert df.attrs["metadata"]["bodies"]["O"]["samples"] == 228
