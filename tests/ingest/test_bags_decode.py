"""The bulk decoder gives exactly what rosbags' per-message deserialisation gives."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pipeline.ingest.bag_decode import (
    CorruptMessages,
    LayoutUnsupported,
    RawBatch,
    Strings,
    decode_batch,
    field_paths,
)
from pipeline.ingest.bag_write import PoseStream, pose_message, typestore_for
from pipeline.ingest.bags import extract_fields

POSE_TYPES = [
    "geometry_msgs/msg/PoseStamped",
    "geometry_msgs/msg/PoseWithCovarianceStamped",
    "nav_msgs/msg/Odometry",
    "geometry_msgs/msg/TransformStamped",
    "tf2_msgs/msg/TFMessage",
]
# (dialect, little endian)
DIALECTS = [("ros1", True), ("cdr", True), ("cdr", False)]

STORES = {"ros1": typestore_for("ros1"), "cdr": typestore_for("mcap")}

floats = st.floats(allow_nan=True, allow_infinity=True, width=64)
frame_ids = st.text(
    alphabet=st.characters(codec="utf-8", exclude_categories=("Cs",)), min_size=0, max_size=12
)


@st.composite
def pose_streams(draw: st.DrawFn, n_min: int = 0) -> list[PoseStream]:
    """Messages with random stamps, poses and frame ids of varying length."""
    n = draw(st.integers(min_value=n_min, max_value=12))
    sec = draw(st.lists(st.integers(0, 2**31 - 1), min_size=n, max_size=n))
    nsec = draw(st.lists(st.integers(0, 999_999_999), min_size=n, max_size=n))
    vals = draw(st.lists(st.lists(floats, min_size=7, max_size=7), min_size=n, max_size=n))
    frames = draw(st.lists(frame_ids, min_size=n, max_size=n))
    children = draw(st.lists(frame_ids, min_size=n, max_size=n))
    arr = np.array(vals, dtype=np.float64).reshape(n, 7)
    stamp = np.array(sec, dtype=np.int64) * 1_000_000_000 + np.array(nsec, dtype=np.int64)
    return [
        PoseStream(
            "/t",
            stamp[i : i + 1],
            arr[i : i + 1, :3],
            arr[i : i + 1, 3:],
            frame_id=frames[i],
            child_frame_id=children[i],
        )
        for i in range(n)
    ]


def serialise(msgs: list, msgtype: str, dialect: str, little: bool) -> RawBatch:
    store = STORES[dialect]
    if dialect == "ros1":
        raw = [bytes(store.serialize_ros1(m, msgtype)) for m in msgs]
    else:
        raw = [bytes(store.serialize_cdr(m, msgtype, little_endian=little)) for m in msgs]
    return RawBatch.from_list(raw)


def reference(msgs_raw: RawBatch, msgtype: str, dialect: str, wanted: list[str]) -> dict:
    """rosbags' own deserialisation of every message, arranged like decode_batch."""
    store = STORES[dialect]
    deser = store.deserialize_ros1 if dialect == "ros1" else store.deserialize_cdr
    msgs = [deser(msgs_raw.message(i), msgtype) for i in range(msgs_raw.count)]
    return extract_fields(msgs, wanted)


def assert_same(bulk: dict, ref: dict) -> None:
    assert set(ref) <= set(bulk)
    for key, want in ref.items():
        have = bulk[key]
        if isinstance(have, Strings):
            # (no messages: rosbags gives no str to tell a string column by)
            assert have.decode() == (want.values() if hasattr(want, "values") else []), key
            continue
        have = np.asarray(have)
        want = np.asarray(want)
        if want.size == 0 and have.shape[:1] == (0,):
            continue  # no elements: rosbags' empty list has no shape to compare
        assert have.shape == want.shape, key
        if have.dtype.kind == "f":
            # bit-exact: NaN payloads, -0.0 and inf included
            assert np.array_equal(_bits(have), _bits(want.astype(have.dtype))), key
        else:
            assert np.array_equal(have.astype(np.int64), want.astype(np.int64)), key


def _bits(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a).view(np.uint64 if a.itemsize == 8 else np.uint32)


def leaf_paths(store, msgtype: str) -> list[str]:
    """Every scalar field of the type (sequence elements as seq[].field)."""
    paths = field_paths(store, msgtype)
    return [p.replace("[36]", "") for p in paths if not p.endswith("[]")]


@pytest.mark.parametrize("msgtype", POSE_TYPES)
@pytest.mark.parametrize(("dialect", "little"), DIALECTS)
@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_bulk_equals_rosbags(msgtype: str, dialect: str, little: bool, data: st.DataObject) -> None:
    store = STORES[dialect]
    streams = data.draw(pose_streams())
    kind = "ros1" if dialect == "ros1" else "mcap"
    if msgtype == "tf2_msgs/msg/TFMessage":
        # several transforms per message, a varying number of them
        groups = data.draw(st.lists(st.integers(0, 3), min_size=1, max_size=5))
        t = store.types
        msgs, k = [], 0
        for g in groups:
            parts = [pose_message(store, "geometry_msgs/msg/TransformStamped", s, 0, kind)
                     for s in streams[k : k + g]]  # fmt: skip
            k += g
            msgs.append(t[msgtype](transforms=parts))
    else:
        msgs = [pose_message(store, msgtype, s, 0, kind) for s in streams]
    batch = serialise(msgs, msgtype, dialect, little)
    wanted = leaf_paths(store, msgtype)
    bulk = decode_batch(batch, store, msgtype, dialect == "cdr", wanted)
    assert_same(bulk, reference(batch, msgtype, dialect, wanted))


@pytest.mark.parametrize(("dialect", "little"), DIALECTS)
@pytest.mark.parametrize(
    ("msgtype", "dtype"),
    [("std_msgs/msg/Float32MultiArray", np.float32), ("std_msgs/msg/Float64MultiArray",
      np.float64), ("std_msgs/msg/Int16MultiArray", np.int16)],
)  # fmt: skip
@settings(max_examples=20, deadline=None)
@given(n=st.integers(1, 6), k=st.integers(0, 5), seed=st.integers(0, 2**32 - 1))
def test_bulk_arrays_equal_rosbags(
    dialect: str, little: bool, msgtype: str, dtype: type, n: int, k: int, seed: int
) -> None:
    store = STORES[dialect]
    t = store.types
    rng = np.random.default_rng(seed)
    msgs = []
    for _ in range(n):
        dims = [t["std_msgs/msg/MultiArrayDimension"](label="x" * int(rng.integers(0, 4)),
                                                      size=k, stride=k)]  # fmt: skip
        layout = t["std_msgs/msg/MultiArrayLayout"](dim=dims, data_offset=0)
        values = (rng.normal(size=k) * 1000).astype(dtype)
        msgs.append(t[msgtype](layout=layout, data=values))
    batch = serialise(msgs, msgtype, dialect, little)
    bulk = decode_batch(batch, store, msgtype, dialect == "cdr", ["data", "layout.data_offset"])
    ref = [store.deserialize_ros1(batch.message(i), msgtype) if dialect == "ros1"
           else store.deserialize_cdr(batch.message(i), msgtype) for i in range(n)]  # fmt: skip
    want = np.stack([m.data for m in ref]) if k else np.zeros((n, 0), dtype)
    assert bulk["data"].shape == (n, k)
    assert np.array_equal(bulk["data"], want)
    assert bulk["data"].dtype == np.dtype(dtype)


def test_ragged_arrays_need_per_message() -> None:
    store = STORES["cdr"]
    t = store.types
    layout = t["std_msgs/msg/MultiArrayLayout"](dim=[], data_offset=0)
    msgs = [t["std_msgs/msg/Float64MultiArray"](layout=layout, data=np.zeros(k)) for k in (2, 3)]
    batch = serialise(msgs, "std_msgs/msg/Float64MultiArray", "cdr", True)
    with pytest.raises(LayoutUnsupported, match="length varies"):
        decode_batch(batch, store, "std_msgs/msg/Float64MultiArray", True, ["data"])


def test_mixed_endianness_needs_per_message() -> None:
    store = STORES["cdr"]
    s = PoseStream("/t", np.array([1, 2]), np.zeros((2, 3)), np.tile([1.0, 0, 0, 0], (2, 1)))
    msgs = [pose_message(store, "geometry_msgs/msg/PoseStamped", s, i, "mcap") for i in (0, 1)]
    raw = [bytes(store.serialize_cdr(msgs[0], "geometry_msgs/msg/PoseStamped")),
           bytes(store.serialize_cdr(msgs[1], "geometry_msgs/msg/PoseStamped",
                                     little_endian=False))]  # fmt: skip
    with pytest.raises(LayoutUnsupported, match="endianness"):
        decode_batch(RawBatch.from_list(raw), store, "geometry_msgs/msg/PoseStamped", True)


@pytest.mark.parametrize("dialect", ["ros1", "cdr"])
def test_truncated_message_is_corrupt(dialect: str) -> None:
    store = STORES[dialect]
    s = PoseStream("/t", np.array([5]), np.ones((1, 3)), np.array([[1.0, 0, 0, 0]]))
    msg = pose_message(store, "geometry_msgs/msg/PoseStamped", s, 0, "ros1" if dialect ==
                       "ros1" else "mcap")  # fmt: skip
    batch = serialise([msg], "geometry_msgs/msg/PoseStamped", dialect, True)
    cut = RawBatch(batch.buf, batch.start, batch.end - 9)
    with pytest.raises(CorruptMessages, match=r"ends inside field 'pose\.position\.x'"):
        decode_batch(cut, store, "geometry_msgs/msg/PoseStamped", dialect == "cdr")


def test_known_layout_values() -> None:
    """A hand-checked ROS1 PoseStamped: seq, stamp, frame id and pose at their offsets."""
    store = STORES["ros1"]
    s = PoseStream("/t", np.array([1_600_000_000_250_000_000]), np.array([[1.5, -2.0, 3.25]]),
                   np.array([[0.5, 0.5, -0.5, 0.5]]), frame_id="map")  # fmt: skip
    msg = pose_message(store, "geometry_msgs/msg/PoseStamped", s, 0, "ros1")
    raw = bytes(store.serialize_ros1(msg, "geometry_msgs/msg/PoseStamped"))
    # 4 seq + 8 stamp + 4 length + 3 "map" + 56 pose
    assert len(raw) == 75
    got = decode_batch(RawBatch.from_list([raw, raw]), store, "geometry_msgs/msg/PoseStamped",
                       False)  # fmt: skip
    assert got["header.stamp.sec"].tolist() == [1_600_000_000] * 2
    assert got["header.stamp.nanosec"].tolist() == [250_000_000] * 2
    assert got["header.frame_id"].decode() == ["map", "map"]
    assert got["pose.position.z"].tolist() == [3.25, 3.25]
    assert got["pose.orientation.w"].tolist() == [0.5, 0.5]
    assert got["pose.orientation.y"].tolist() == [-0.5, -0.5]
    assert got["pose.orientation.z"].tolist() == [0.5, 0.5]


def _interleave(batch: RawBatch, gap: int) -> RawBatch:
    """The same messages at a constant stride in a larger buffer (another topic between)."""
    size = int(batch.end[0] - batch.start[0])
    n = batch.count
    buf = np.full(n * (size + gap) + 3, 0xAB, dtype=np.uint8)
    start = 3 + np.arange(n, dtype=np.int64) * (size + gap)
    for i in range(n):
        buf[start[i] : start[i] + size] = batch.buf[batch.start[i] : batch.end[i]]
    return RawBatch(buf, start, start + size)


@pytest.mark.parametrize("msgtype", POSE_TYPES[:4])
@pytest.mark.parametrize(("dialect", "little"), DIALECTS)
@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(n=st.integers(64, 150), gap=st.integers(0, 40), frame=frame_ids, seed=st.integers(0, 99))
def test_uniform_batches_equal_rosbags(
    msgtype: str, dialect: str, little: bool, n: int, gap: int, frame: str, seed: int
) -> None:
    """Many messages of one layout (the fixed-offset path), in place at a stride, and the
    same with one message whose strings split differently (the general walk)."""
    from pipeline.ingest.bag_decode import _uniform, _wanted, type_tokens

    store = STORES[dialect]
    kind = "ros1" if dialect == "ros1" else "mcap"
    rng = np.random.default_rng(seed)
    vals = rng.normal(size=(n, 7))
    vals[rng.integers(0, n, 3), rng.integers(0, 7, 3)] = np.nan
    stamp = rng.integers(0, 2**31 - 1, n) * 1_000_000_000 + rng.integers(0, 10**9, n)
    frames = [frame + "xy"] * n
    children = ["c"] * n
    frames[n // 2], children[n // 2] = frame + "x", "cy"  # same size, other layout
    # one frame id throughout; one message's frame id with other text of the same length
    swapped = [frame + ("yx" if i == n // 3 else "xy") for i in range(n)]
    has_child = msgtype in ("nav_msgs/msg/Odometry", "geometry_msgs/msg/TransformStamped")
    for mixed, ids in [(False, frames[:1] * n), (False, swapped)] + [(True, frames)] * has_child:
        streams = [
            PoseStream("/t", stamp[i : i + 1], vals[i : i + 1, :3], vals[i : i + 1, 3:],
                       frame_id=ids[i], child_frame_id=children[i] if mixed else children[0])
            for i in range(n)
        ]  # fmt: skip
        msgs = [pose_message(store, msgtype, s, 0, kind) for s in streams]
        packed = serialise(msgs, msgtype, dialect, little)
        sizes = packed.end - packed.start
        batch = _interleave(packed, gap) if (sizes == sizes[0]).all() else packed
        wanted = leaf_paths(store, msgtype)
        tokens = type_tokens(store, msgtype, dialect == "cdr")
        fast = _uniform(batch, tokens, _wanted(frozenset(wanted)), dialect == "cdr",
                        "<" if little else ">")  # fmt: skip
        assert (fast is None) == mixed
        ref = reference(batch, msgtype, dialect, wanted)
        for views in (False, True):  # copied fields, and views of the messages where they can be
            bulk = decode_batch(batch, store, msgtype, dialect == "cdr", wanted, views=views)
            assert_same(bulk, ref)
            arrays = [v for v in bulk.values() if isinstance(v, np.ndarray) and v.size]
            shared = [np.shares_memory(v, batch.buf) for v in arrays]
            # one stride throughout: in place, unless the byte order is foreign
            assert any(shared) == (views and not mixed and little)
            assert not any(v.flags.writeable for v, sh in zip(arrays, shared, strict=True) if sh)
