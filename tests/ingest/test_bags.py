"""Reading poses and arrays from tiny bags of every container, built in tmp_path."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Writer2
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from pipeline.core.errors import IngestError, PipelineError
from pipeline.ingest.bag_write import COMPRESSIONS, KINDS, PoseStream, pose_message, write_bag
from pipeline.ingest.bags import list_topics, read_array_topic, read_poses

T0 = 1_700_000_000_000_000_000  # ns
N = 40
PERIOD = 4_000_000  # 250 Hz


def streams(n: int = N) -> list[PoseStream]:
    rng = np.random.default_rng(7)
    stamp = T0 + np.arange(n) * PERIOD
    out = []
    for k, (topic, child) in enumerate([("/mocap/a", "A"), ("/mocap/b", "B")]):
        # a smooth rotation about a random axis: consecutive samples in one hemisphere
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        angle = 0.3 + 0.05 * np.arange(n) + rng.uniform(0, 0.01, n)
        q = np.column_stack([np.cos(angle / 2), np.outer(np.sin(angle / 2), axis)])
        pos = rng.normal(size=(n, 3)) + k
        out.append(PoseStream(topic, stamp + k * 1000, pos, q, stamp + 1_500_000,
                              frame_id="world", child_frame_id=child))  # fmt: skip
    return out


def bag_path(tmp_path: Path, kind: str, name: str = "run") -> Path:
    return tmp_path / (f"{name}.bag" if kind == "ros1" else name)


TYPES = [
    "geometry_msgs/msg/PoseStamped",
    "geometry_msgs/msg/PoseWithCovarianceStamped",
    "nav_msgs/msg/Odometry",
    "geometry_msgs/msg/TransformStamped",
    "tf2_msgs/msg/TFMessage",
]
CASES = [(k, c) for k in KINDS for c in COMPRESSIONS[k]]


@pytest.mark.parametrize(("kind", "compression"), CASES)
@pytest.mark.parametrize("msgtype", TYPES)
def test_round_trip(tmp_path: Path, kind: str, compression: str | None, msgtype: str) -> None:
    data = streams()
    path = write_bag(bag_path(tmp_path, kind), kind, data, msgtype, compression)
    tf = msgtype.endswith("TFMessage")
    bodies = {"A": "/mocap/a" + ("#A" if tf else ""), "B": "/mocap/b" + ("#B" if tf else "")}
    df = read_poses(path, bodies)
    # the bodies' stamps differ by 1 us, well inside a quarter period: one row per frame
    assert df.shape == (N, 21)
    np.testing.assert_array_equal(df["t"].to_numpy(), np.arange(N) * PERIOD / 1e9)
    for name, s in zip("AB", data, strict=True):
        np.testing.assert_array_equal(df[[f"{name}.x", f"{name}.y", f"{name}.z"]], s.position)
        quat = df[[f"{name}.qw", f"{name}.qx", f"{name}.qy", f"{name}.qz"]].to_numpy()
        np.testing.assert_array_equal(quat, s.quaternion)
    meta = df.attrs["metadata"]
    assert meta["storage"] == ("ros1" if kind == "ros1" else kind)
    assert meta["absolute_start_ns"] == T0
    assert meta["absolute_start"] == pytest.approx(T0 / 1e9)
    assert meta["time_source"] == "header"
    assert meta["bodies"]["A"]["decoder"] == "bulk"
    assert meta["bodies"]["B"]["samples"] == N
    assert meta["bodies"]["B"]["frame_ids"] == ["world"]
    assert list_topics(path) == {"/mocap/a": msgtype, "/mocap/b": msgtype}


def test_euler_columns(tmp_path: Path) -> None:
    yaw = np.linspace(-3.0, 3.0, 10)
    q = np.stack([np.cos(yaw / 2), 0 * yaw, 0 * yaw, np.sin(yaw / 2)], axis=1)
    s = PoseStream("/p", T0 + np.arange(10) * PERIOD, np.zeros((10, 3)), q)
    df = read_poses(write_bag(tmp_path / "e.bag", "ros1", [s]), {"P": "/p"})
    np.testing.assert_allclose(df["P.yaw"], yaw, atol=1e-12)
    np.testing.assert_allclose(df[["P.roll", "P.pitch"]], 0.0, atol=1e-12)


@pytest.mark.parametrize("kind", KINDS)
def test_record_time(tmp_path: Path, kind: str) -> None:
    path = write_bag(bag_path(tmp_path, kind), kind, streams())
    df = read_poses(path, {"A": "/mocap/a"}, time_source="record")
    meta = df.attrs["metadata"]
    assert meta["time_source"] == "record"
    assert meta["absolute_start_ns"] == T0 + 1_500_000
    np.testing.assert_array_equal(df["t"].to_numpy(), np.arange(N) * PERIOD / 1e9)


@pytest.mark.parametrize("kind", KINDS)
def test_duplicates_out_of_order_and_frozen(tmp_path: Path, kind: str) -> None:
    n = 30
    stamp = T0 + np.arange(n, dtype=np.int64) * PERIOD
    stamp[10] = stamp[9]  # duplicate
    stamp[20] = stamp[18]  # out of order (stamp 19 arrives before it)
    stamp[21] = stamp[19] - 5  # out of order
    pos = np.arange(3 * n, dtype=np.float64).reshape(n, 3)
    pos[25:29] = pos[24]  # 4 bit-identical copies of sample 24: frozen
    q = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
    record = T0 + np.arange(n, dtype=np.int64) * PERIOD  # arrival order as written
    s = PoseStream("/p", stamp, pos, q, record)
    path = write_bag(bag_path(tmp_path, kind), kind, [s])
    df = read_poses(path, {"P": "/p"})
    counts = df.attrs["metadata"]["bodies"]["P"]
    assert counts["duplicates_dropped"] == 1
    assert counts["out_of_order_dropped"] == 2
    assert counts["samples"] == n - 3
    assert counts["held"] == 4
    # the slots of the dropped samples 10, 20 and 21 are empty in its own timeline
    assert (counts["lost_invalid"], counts["lost_missing"], counts["lost"]) == (0, 3, 3)
    assert counts["valid"] == n - 3 - 4
    assert np.all(np.diff(df["t"].to_numpy()) > 0)
    frozen_rows = df["t"].to_numpy() > (stamp[24] - T0) / 1e9
    assert df.loc[frozen_rows, "P.x"].isna().sum() == 4
    # the original of the frozen run was measured and is kept
    assert df["P.x"].to_numpy()[np.flatnonzero(frozen_rows)[0] - 1] == pos[24, 0]


def test_min_repeats(tmp_path: Path) -> None:
    n = 12
    pos = np.arange(3 * n, dtype=np.float64).reshape(n, 3)
    pos[5:7] = pos[4]  # two copies: below the default of 3
    s = PoseStream("/p", T0 + np.arange(n) * PERIOD, pos, np.tile([1.0, 0, 0, 0], (n, 1)))
    path = write_bag(tmp_path / "f.bag", "ros1", [s])
    assert read_poses(path, {"P": "/p"}).attrs["metadata"]["bodies"]["P"]["held"] == 0
    assert (
        read_poses(path, {"P": "/p"}, min_repeats=2).attrs["metadata"]["bodies"]["P"]["held"] == 2
    )


@pytest.mark.parametrize("kind", KINDS)
def test_tf_children_and_static(tmp_path: Path, kind: str) -> None:
    """Two bodies on one /tf topic, a /tf_static transform kept apart in metadata."""
    data = streams()
    store = get_typestore(Stores.ROS2_HUMBLE)
    if kind == "ros1":
        store = get_typestore(Stores.ROS1_NOETIC)
        store.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms",
                                          "tf2_msgs/msg/TFMessage"))  # fmt: skip
    ts = "geometry_msgs/msg/TransformStamped"
    tfm = store.types["tf2_msgs/msg/TFMessage"]
    msgs = [
        (int(data[0].stamp_ns[i]),
         tfm(transforms=[pose_message(store, ts, s, i, kind) for s in data]))
        for i in range(N)
    ]  # fmt: skip
    static_pose = PoseStream("/x", np.array([T0 - 10**9]), np.array([[0.1, 0.2, 0.3]]),
                             np.array([[1.0, 0.0, 0.0, 0.0]]), frame_id="world",
                             child_frame_id="tank")  # fmt: skip
    static = [(T0, tfm(transforms=[pose_message(store, ts, static_pose, 0, kind)]))]
    extra = {"/tf": ("tf2_msgs/msg/TFMessage", msgs), "/tf_static": ("tf2_msgs/msg/TFMessage",
             static)}  # fmt: skip
    path = write_bag(bag_path(tmp_path, kind), kind, [], extra=extra)
    df = read_poses(path, {"A": "/tf#A", "B": "/tf#B"})
    np.testing.assert_array_equal(df[["A.x", "A.y", "A.z"]], data[0].position)
    np.testing.assert_array_equal(df[["B.x", "B.y", "B.z"]], data[1].position)
    (entry,) = df.attrs["metadata"]["static_transforms"]
    assert entry["parent"] == "world"
    assert entry["child"] == "tank"
    assert entry["translation"] == [0.1, 0.2, 0.3]
    assert entry["rotation_wxyz"] == [1.0, 0.0, 0.0, 0.0]
    assert entry["stamp_ns"] == T0 - 10**9
    # the static transform's early stamp does not move the run's start
    assert df.attrs["metadata"]["absolute_start_ns"] == T0
    with pytest.raises(IngestError, match=r"child frames present: A, B") as err:
        read_poses(path, {"C": "/tf#C"})
    assert str(path) in str(err.value)
    with pytest.raises(IngestError, match=r"name the body's child frame as /tf#CHILD"):
        read_poses(path, {"C": "/tf"})


@pytest.mark.parametrize("kind", ["sqlite3", "mcap"])
def test_bare_storage_file(tmp_path: Path, kind: str) -> None:
    folder = write_bag(tmp_path / "run", kind, streams())
    (storage,) = [p for p in folder.iterdir() if p.suffix in (".db3", ".mcap")]
    bare = tmp_path / f"bare{storage.suffix}"
    shutil.copy(storage, bare)
    df = read_poses(bare, {"A": "/mocap/a"})
    np.testing.assert_array_equal(df[["A.x", "A.y", "A.z"]], streams()[0].position)


def test_definitions_only_in_the_bag(tmp_path: Path) -> None:
    """A lab message type no distribution knows, with a header, read from mcap schemas."""
    msgdef = "std_msgs/Header header\nfloat64[] data\nstring note\n"
    store = get_typestore(Stores.ROS2_HUMBLE)
    store.register(get_types_from_msg(msgdef, "lab_msgs/msg/PwmStamped"))
    cls = store.types["lab_msgs/msg/PwmStamped"]
    t = store.types
    path = tmp_path / "lab"
    with Writer2(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection("/pwm", "lab_msgs/msg/PwmStamped", typestore=store)
        for i in range(5):
            stamp = t["builtin_interfaces/msg/Time"](sec=100 + i, nanosec=0)
            header = t["std_msgs/msg/Header"](stamp=stamp, frame_id="")
            msg = cls(header=header, data=np.array([1500.0 + i, 1400.0 - i]), note="x" * i)
            writer.write(conn, T0 + i * 10**8, store.serialize_cdr(msg, "lab_msgs/msg/PwmStamped"))
    assert "lab_msgs/msg/PwmStamped" not in get_typestore(Stores.LATEST).fielddefs
    t_s, values, start = read_array_topic(path, "/pwm")
    assert start == 100.0
    np.testing.assert_array_equal(t_s, np.arange(5.0))
    np.testing.assert_array_equal(values[:, 0], 1500.0 + np.arange(5))
    t_r, _, start_r = read_array_topic(path, "/pwm", time_source="record")
    assert start_r == pytest.approx(T0 / 1e9)
    np.testing.assert_allclose(t_r, np.arange(5) * 0.1, atol=1e-12)


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("msgtype", ["std_msgs/msg/Float32MultiArray",
                                     "std_msgs/msg/Float64MultiArray"])  # fmt: skip
def test_array_topic(tmp_path: Path, kind: str, msgtype: str) -> None:
    store = get_typestore(Stores.ROS1_NOETIC if kind == "ros1" else Stores.ROS2_HUMBLE)
    t = store.types
    values = 1500.0 + np.arange(24, dtype=np.float64).reshape(8, 3) * 0.5  # exact in float32
    msgs = []
    for i, row in enumerate(values):
        layout = t["std_msgs/msg/MultiArrayLayout"](dim=[], data_offset=0)
        data = row.astype(np.float32 if "32" in msgtype else np.float64)
        msgs.append((T0 + i * 20_000_000, t[msgtype](layout=layout, data=data)))
    path = write_bag(bag_path(tmp_path, kind), kind, [], extra={"/pwm": (msgtype, msgs)})
    t_s, got, start = read_array_topic(path, "/pwm")  # no header: record time
    assert start == pytest.approx(T0 / 1e9)
    np.testing.assert_allclose(t_s, np.arange(8) * 0.02, atol=1e-12)
    np.testing.assert_array_equal(got, values)
    with pytest.raises(IngestError, match=r"has type std_msgs/msg/Float\d\dMultiArray, not a pose"):
        read_poses(path, {"A": "/pwm"})


@pytest.mark.parametrize(
    ("kind", "compression"), [("ros1", None), ("ros1", "lz4"), ("mcap", None), ("mcap", "storage")]
)
def test_many_chunks_and_batches(
    tmp_path: Path, kind: str, compression: str | None, monkeypatch
) -> None:
    """Chunks used in place (uncompressed, memory-mapped) or merged into decode batches
    (decompressed) give what rosbags' iterator gives."""
    from rosbags.highlevel import AnyReader

    from pipeline.ingest import bag_bulk

    monkeypatch.setattr(bag_bulk, "BATCH_BYTES", 5000)
    n = 300 if kind == "ros1" else 5000  # mcap chunks close at 1 MiB
    data = streams(n)
    path = write_bag(bag_path(tmp_path, kind), kind, data, compression=compression,
                     chunk_bytes=2000)  # fmt: skip
    df = read_poses(path, {"A": "/mocap/a", "B": "/mocap/b"}, time_source="record")
    with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
        conns = [c for c in reader.connections if c.topic == "/mocap/b"]
        ref = [(t, reader.deserialize(raw, c.msgtype).pose.position.y)
               for c, t, raw in reader.messages(connections=conns)]  # fmt: skip
        if kind == "mcap":
            assert len(reader.readers[0].storage.storages[0].chunks) >= 2
    assert df.shape[0] == n
    np.testing.assert_array_equal(df["B.y"].to_numpy(), [y for _, y in ref])
    np.testing.assert_array_equal(
        df["t"].to_numpy(), (np.array([t for t, _ in ref]) - ref[0][0]) / 1e9
    )


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("msgtype", ["nav_msgs/msg/Odometry", "tf2_msgs/msg/TFMessage"])
def test_per_message_fallback_gives_the_same_table(
    tmp_path: Path, kind: str, msgtype: str, monkeypatch
) -> None:
    from pipeline.ingest import bags
    from pipeline.ingest.bag_decode import LayoutUnsupported

    path = write_bag(bag_path(tmp_path, kind), kind, streams(), msgtype)
    spec = {"A": "/mocap/a#A", "B": "/mocap/b#B"}
    bulk = read_poses(path, spec)

    def unsupported(*args, **kwargs):
        raise LayoutUnsupported("forced")

    monkeypatch.setattr(bags, "decode_batch", unsupported)
    slow = read_poses(path, spec)
    assert slow.attrs["metadata"]["bodies"]["A"]["decoder"] == "per-message"
    assert bulk.attrs["metadata"]["bodies"]["A"]["decoder"] == "bulk"
    assert bulk.equals(slow)


@pytest.mark.parametrize("compression", [None, "message"])
def test_mcap_without_index_uses_rosbags_iterator(
    tmp_path: Path, compression: str | None, monkeypatch
) -> None:
    from pipeline.ingest import bag_bulk

    path = write_bag(tmp_path / "m", "mcap", streams(), compression=compression)
    indexed = read_poses(path, {"A": "/mocap/a", "B": "/mocap/b"})
    monkeypatch.setattr(bag_bulk, "mcap_pieces", lambda *args: None)
    scanned = read_poses(path, {"A": "/mocap/a", "B": "/mocap/b"})
    assert indexed.equals(scanned)


def test_sqlite_without_definitions_uses_the_default_store(tmp_path: Path) -> None:
    """Older rosbag2 sqlite3 files carry no message definitions."""
    import sqlite3

    folder = write_bag(tmp_path / "old", "sqlite3", streams())
    (db,) = folder.glob("*.db3")
    with sqlite3.connect(db) as conn:
        conn.execute("DELETE FROM message_definitions")
    df = read_poses(folder, {"A": "/mocap/a"})
    np.testing.assert_array_equal(df[["A.x", "A.y", "A.z"]], streams()[0].position)


@pytest.mark.parametrize("kind", KINDS)
def test_topic_without_messages(tmp_path: Path, kind: str) -> None:
    empty = PoseStream("/quiet", np.zeros(0, np.int64), np.zeros((0, 3)), np.zeros((0, 4)))
    path = write_bag(bag_path(tmp_path, kind), kind, [streams()[0], empty])
    # alone or beside a body with messages: an error naming the topic and the body (no
    # stage downstream could use an all-NaN body; the filter would blame processed/)
    for bodies in ({"Q": "/quiet"}, {"A": "/mocap/a", "Q": "/quiet"}):
        with pytest.raises(IngestError, match=r"topic /quiet \(body Q\) holds no messages"):
            read_poses(path, bodies)
    assert read_poses(path, {"A": "/mocap/a"})["A.x"].notna().all()


# ----------------------------------------------------------------------------- bad input


@pytest.fixture
def good_bag(tmp_path: Path) -> Path:
    return write_bag(tmp_path / "good.bag", "ros1", streams(200))


def test_empty_file(tmp_path: Path) -> None:
    for name in ("empty.bag", "empty.mcap", "empty.db3"):
        path = tmp_path / name
        path.write_bytes(b"")
        with pytest.raises(IngestError, match=r"the file is empty") as err:
            read_poses(path, {"A": "/a"})
        assert err.value.path == str(path)


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(IngestError, match=r"no such file"):
        list_topics(tmp_path / "nope.bag")


def test_missing_topic_lists_the_topics(good_bag: Path) -> None:
    with pytest.raises(IngestError, match=r"no topic /nope in the bag; topics it has: "
                       r"/mocap/a \(geometry_msgs/msg/PoseStamped\), /mocap/b") as err:  # fmt: skip
        read_poses(good_bag, {"A": "/nope"})
    assert isinstance(err.value, PipelineError)
    assert str(err.value).startswith(f"{good_bag}: ")


def test_wrong_message_type(tmp_path: Path) -> None:
    store = get_typestore(Stores.ROS1_NOETIC)
    msgs = [(T0 + i, store.types["std_msgs/msg/String"](data="hi")) for i in range(3)]
    path = write_bag(tmp_path / "s.bag", "ros1", [], extra={"/chat": ("std_msgs/msg/String", msgs)})
    with pytest.raises(IngestError, match=r"topic /chat \(body A\) has type std_msgs/msg/String, "
                       r"not a pose type"):  # fmt: skip
        read_poses(path, {"A": "/chat"})
    with pytest.raises(IngestError, match=r"topic /chat has type std_msgs/msg/String, not an "
                       r"array type"):  # fmt: skip
        read_array_topic(path, "/chat")


def test_child_frame_on_a_type_without_one(good_bag: Path) -> None:
    with pytest.raises(IngestError, match=r"which has no child frame; give the topic without '#A'"):
        read_poses(good_bag, {"A": "/mocap/a#A"})


def test_array_read_of_a_pose_topic(good_bag: Path) -> None:
    with pytest.raises(IngestError, match=r"geometry_msgs/msg/PoseStamped, not an array type"):
        read_array_topic(good_bag, "/mocap/a")


@pytest.mark.parametrize("fraction", [0.2, 0.5, 0.9, 0.999])
def test_truncated_ros1(tmp_path: Path, good_bag: Path, fraction: float) -> None:
    raw = good_bag.read_bytes()
    cut = tmp_path / "cut.bag"
    cut.write_bytes(raw[: int(len(raw) * fraction)])
    with pytest.raises(IngestError, match=r"corrupt or truncated bag|rosbag reindex") as err:
        read_poses(cut, {"A": "/mocap/a"})
    assert err.value.path == str(cut)


@pytest.mark.parametrize("compression", [None, "bz2", "lz4"])
def test_corrupt_ros1_chunk(tmp_path: Path, compression: str | None) -> None:
    path = write_bag(tmp_path / "c.bag", "ros1", streams(200), compression=compression)
    raw = bytearray(path.read_bytes())
    # overwrite 300 bytes a third into the file: inside the chunk data, past the
    # connection records at its start (whose definitions are never read)
    mid = len(raw) // 3
    raw[mid : mid + 300] = b"\xff" * 300
    bad = tmp_path / "bad.bag"
    bad.write_bytes(bytes(raw))
    with pytest.raises(IngestError, match=r"corrupt"):
        read_poses(bad, {"A": "/mocap/a", "B": "/mocap/b"})


@pytest.mark.parametrize("kind", ["sqlite3", "mcap"])
def test_truncated_ros2(tmp_path: Path, kind: str) -> None:
    folder = write_bag(tmp_path / "run", kind, streams(200))
    (storage,) = [p for p in folder.iterdir() if p.suffix in (".db3", ".mcap")]
    raw = storage.read_bytes()
    storage.write_bytes(raw[: len(raw) // 2])
    with pytest.raises(IngestError, match=r"corrupt or truncated bag|cannot read bag"):
        read_poses(folder, {"A": "/mocap/a"})


def test_garbage_files(tmp_path: Path) -> None:
    for name in ("junk.bag", "junk.mcap", "junk.db3"):
        path = tmp_path / name
        path.write_bytes(b"this is not a bag at all\n" * 40)
        with pytest.raises(IngestError) as err:
            list_topics(path)
        assert err.value.path == str(path)


def test_bad_time_source(good_bag: Path) -> None:
    with pytest.raises(IngestError, match=r"time_source must be 'header' or 'record', got 'wall'"):
        read_poses(good_bag, {"A": "/mocap/a"}, time_source="wall")


@pytest.mark.parametrize("text", ["80,80,80", "7", "12,1,2", "0,599996000000"])
def test_sqlite_integer_lists_parse(text: str) -> None:
    """group_concat's integer lists (record times, blob lengths) parse exactly."""
    from pipeline.ingest.bag_bulk import _ints

    assert _ints(text).tolist() == [int(v) for v in text.split(",")]


@pytest.mark.parametrize("text", ["80,x,80", "1.5,2", "80,,80"])
def test_sqlite_integer_lists_reject_other_text(text: str) -> None:
    from pipeline.ingest.bag_bulk import BagCorrupt, _ints

    with pytest.raises(BagCorrupt, match="non-integer"):
        _ints(text)
