"""The ROS2 sqlite3 fetch: blob splitting, rows stored oddly, record order, threads."""

from __future__ import annotations

import sqlite3
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pipeline.core import threads
from pipeline.core.errors import IngestError
from pipeline.ingest import bag_bulk
from pipeline.ingest.bag_write import PoseStream, pose_message, typestore_for, write_bag
from pipeline.ingest.bags import read_poses

T0 = 1_700_000_000_000_000_000  # ns
N = 90
FRAMES = ["w", "world", "a_much_longer_frame_id"]  # three CDR message lengths


def ragged_stream() -> PoseStream:
    """A pose topic whose header frame id (so the message length) changes message by message."""
    rng = np.random.default_rng(3)
    angle = 0.2 + 0.04 * np.arange(N)  # a smooth turn: no sign flips to undo
    axis = np.array([0.36, 0.48, 0.8])
    q = np.column_stack([np.cos(angle / 2), np.outer(np.sin(angle / 2), axis)])
    return PoseStream("/mocap/c", T0 + np.arange(N) * 4_000_000, rng.normal(size=(N, 3)), q)


def write_ragged(folder: Path) -> Path:
    """A sqlite3 bag: /mocap/a of one message length, /mocap/c of three."""
    s = ragged_stream()
    store = typestore_for("sqlite3")
    msgs = []
    for i in range(N):
        one = PoseStream(s.topic, s.stamp_ns, s.position, s.quaternion, frame_id=FRAMES[i % 3])
        msgs.append((int(s.stamp_ns[i]) + 1000, pose_message(store, "geometry_msgs/msg/PoseStamped", one, i, "sqlite3")))
    even = PoseStream("/mocap/a", s.stamp_ns, s.position[::-1].copy(), s.quaternion)
    return write_bag(folder, "sqlite3", [even], extra={s.topic: ("geometry_msgs/msg/PoseStamped", msgs)})


def database(folder: Path) -> Path:
    (db,) = folder.glob("*.db3")
    return db


def test_messages_of_several_lengths(tmp_path: Path) -> None:
    folder = write_ragged(tmp_path / "run")
    with sqlite3.connect(database(folder)) as c:
        lengths = {r[0] for r in c.execute("SELECT DISTINCT length(data) FROM messages m JOIN topics t ON m.topic_id = t.id WHERE t.name = '/mocap/c'")}
    assert len(lengths) == 3
    df = read_poses(folder, {"C": "/mocap/c", "A": "/mocap/a"})
    s = ragged_stream()
    np.testing.assert_array_equal(df[["C.x", "C.y", "C.z"]], s.position)
    np.testing.assert_array_equal(df[["C.qw", "C.qx", "C.qy", "C.qz"]], s.quaternion)
    np.testing.assert_array_equal(df[["A.x", "A.y", "A.z"]], s.position[::-1])
    assert df.attrs["metadata"]["bodies"]["C"]["frame_ids"] == sorted(FRAMES)


@pytest.mark.parametrize("ragged", [False, True])
def test_blobs_stored_as_text(tmp_path: Path, ragged: bool) -> None:
    """Rows whose data SQLite holds as TEXT (length() counts characters, up to a NUL)."""
    folder = write_ragged(tmp_path / "run")
    bodies = {"C": "/mocap/c"} if ragged else {"A": "/mocap/a"}
    expected = read_poses(folder, bodies)
    with sqlite3.connect(database(folder)) as c:
        c.execute("UPDATE messages SET data = CAST(data AS TEXT) WHERE id % 3 = 0")
        assert c.execute("SELECT count(*) FROM messages WHERE typeof(data) = 'text'").fetchone()[0] > 0
    got = read_poses(folder, bodies)
    pd.testing.assert_frame_equal(got, expected)


def test_rows_out_of_record_order(tmp_path: Path) -> None:
    """Rows stored in another order than their record times still come in arrival order."""
    folder = write_ragged(tmp_path / "run")
    bodies = {"C": "/mocap/c", "A": "/mocap/a"}
    expected = read_poses(folder, bodies)
    with sqlite3.connect(database(folder)) as c:
        c.execute("CREATE TABLE shuffled AS SELECT * FROM messages ORDER BY (id * 7919) % 1013")
        c.execute("DELETE FROM messages")
        c.execute("INSERT INTO messages (topic_id, timestamp, data) SELECT topic_id, timestamp, data FROM shuffled")
        c.execute("DROP TABLE shuffled")
        stamps = [r[0] for r in c.execute("SELECT timestamp FROM messages ORDER BY id")]
    assert stamps != sorted(stamps)
    pd.testing.assert_frame_equal(read_poses(folder, bodies), expected)


def test_a_row_without_data_is_corrupt(tmp_path: Path) -> None:
    folder = write_ragged(tmp_path / "run")
    with sqlite3.connect(database(folder)) as c:
        c.execute("CREATE TABLE m2 (id INTEGER PRIMARY KEY, topic_id INTEGER, timestamp INTEGER, data BLOB)")
        c.execute("INSERT INTO m2 SELECT * FROM messages")
        c.execute("UPDATE m2 SET data = NULL WHERE id = 5")
        c.execute("DROP TABLE messages")
        c.execute("ALTER TABLE m2 RENAME TO messages")
    with pytest.raises(IngestError, match=r"corrupt or truncated bag: .*holds no data"):
        read_poses(folder, {"C": "/mocap/c", "A": "/mocap/a"})


def test_a_failing_query_in_a_worker_is_one_error(tmp_path: Path) -> None:
    """An SQL error in a fetching thread surfaces as the bag's error, not a traceback."""
    folder = write_ragged(tmp_path / "run")
    with sqlite3.connect(database(folder)) as c:
        c.execute("ALTER TABLE messages RENAME COLUMN data TO payload")
    with pytest.raises(IngestError, match=r"cannot read messages"):
        read_poses(folder, {"C": "/mocap/c", "A": "/mocap/a"})


@pytest.mark.parametrize("kind", ["ros1", "sqlite3", "mcap"])
def test_threads_do_not_change_the_table(tmp_path: Path, kind: str, monkeypatch: pytest.MonkeyPatch) -> None:
    s = ragged_stream()
    streams = [PoseStream(f"/mocap/{k}", s.stamp_ns + k, s.position + k, s.quaternion) for k in range(4)]
    path = write_bag(tmp_path / ("run.bag" if kind == "ros1" else "run"), kind, streams)
    bodies = {f"B{k}": f"/mocap/{k}" for k in range(4)}

    def read(cpus: int) -> pd.DataFrame:
        monkeypatch.setattr(threads, "usable_cpus", lambda: cpus)
        monkeypatch.setattr(bag_bulk, "usable_cpus", lambda: cpus)
        return read_poses(path, bodies)

    serial, parallel = read(1), read(3)  # three threads for four topics, whatever the machine
    pd.testing.assert_frame_equal(parallel, serial)
    assert parallel.attrs == serial.attrs
    for k in range(4):
        np.testing.assert_array_equal(parallel[[f"B{k}.x", f"B{k}.y", f"B{k}.z"]], s.position + k)
