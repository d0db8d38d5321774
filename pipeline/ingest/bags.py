"""Motion capture (and PWM arrays) from ROS bags: ROS1 .bag, ROS2 folders, bare .mcap/.db3.

Poses come from geometry_msgs PoseStamped, PoseWithCovarianceStamped, TransformStamped,
nav_msgs Odometry and tf2_msgs TFMessage (``"/tf#CHILD"`` picks the transforms whose
child_frame_id is CHILD; /tf_static transforms are reported apart, in the metadata).
The bag is opened by :mod:`.bag_open` (message types from the bag's own definitions,
else the distribution's default store); each topic's messages are decoded all at once
(:mod:`.bag_decode`) from raw bytes fetched in bulk (:mod:`.bag_bulk`); a batch the bulk
decoder cannot handle is deserialised message by message by rosbags.

Time: the header stamp (default) or the record time; t is seconds from
``absolute_start``, the earliest stamp of the selected topics (header stamps may precede
the bag's own start).
"""

from __future__ import annotations

from collections.abc import Collection, Mapping
from contextlib import closing
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from numpy.lib.stride_tricks import as_strided
from rosbags.serde import SerdeError

from pipeline.core.errors import IngestError
from pipeline.core.threads import ordered_map
from pipeline.ingest.bag_decode import field_paths

from .bag_bulk import BagCorrupt, Piece
from .bag_decode import CorruptMessages, LayoutUnsupported, RawBatch, Strings, Text, decode_batch
from .bag_open import Bag
from .held import HeldRule, held_rule
from .pose import BodyTrack, drop_unordered, pose_table, track_from_stamps

TIME_SOURCES = ("header", "record")

STAMP = ("header.stamp.sec", "header.stamp.nanosec")
POSE_TYPES: dict[str, tuple[str, str]] = {
    "geometry_msgs/msg/PoseStamped": ("pose.position", "pose.orientation"),
    "geometry_msgs/msg/PoseWithCovarianceStamped": ("pose.pose.position", "pose.pose.orientation"),
    "nav_msgs/msg/Odometry": ("pose.pose.position", "pose.pose.orientation"),
    "geometry_msgs/msg/TransformStamped": ("transform.translation", "transform.rotation"),
    "tf2_msgs/msg/TFMessage": (
        "transforms[].transform.translation",
        "transforms[].transform.rotation",
    ),
}
CHILD_TYPES = (
    "nav_msgs/msg/Odometry",
    "geometry_msgs/msg/TransformStamped",
    "tf2_msgs/msg/TFMessage",
)
"""Pose types with a child_frame_id (``TOPIC#CHILD`` selects by it)."""
ARRAY_TYPES = tuple(
    f"std_msgs/msg/{k}MultiArray"
    for k in ("Float32", "Float64", "Int8", "Int16", "Int32", "Int64",
              "UInt8", "UInt16", "UInt32", "UInt64", "Byte")
)  # fmt: skip


# ----------------------------------------------------------------------------- decoding


def _decode_piece(bag: Bag, piece: Piece, msgtype: str, wanted: Collection[str]) -> _Decoded:
    """Decode one piece in bulk, or message by message when the layout needs it."""
    decoder = "bulk"
    try:
        # views of the piece's bytes where possible: the callers copy what they keep
        got = decode_batch(piece.batch, bag.typestore, msgtype, bag.cdr, wanted, views=True)
    except LayoutUnsupported:
        decoder = "per-message"
        try:
            got = _per_message(bag, piece.batch, msgtype, wanted)
        except CorruptMessages as err:
            raise IngestError(
                bag.path, f"corrupt {msgtype} message on {piece.topic}: {err}"
            ) from err
    except CorruptMessages as err:
        raise IngestError(bag.path, f"corrupt {msgtype} messages on {piece.topic}: {err}") from err
    fields = {k: Text.from_strings(v) if isinstance(v, Strings) else v for k, v in got.items()}
    return _Decoded(fields, piece.record_ns, decoder)


@dataclass(frozen=True)
class _Decoded:
    fields: dict[str, Any]
    record_ns: np.ndarray
    decoder: str


def _per_message(
    bag: Bag, batch: RawBatch, msgtype: str, wanted: Collection[str]
) -> dict[str, Any]:
    """rosbags' deserialisation of every message, arranged like :func:`decode_batch`."""
    msgs = []
    for i in range(batch.count):
        try:
            msgs.append(bag.deserialize(batch.message(i), msgtype))
        except (SerdeError, Exception) as err:
            raise CorruptMessages(f"message {i}: {err}") from err
    return extract_fields(msgs, wanted)


def extract_fields(msgs: list[Any], wanted: Collection[str]) -> dict[str, Any]:
    """Fields ``wanted`` of deserialised messages, in the layout of ``decode_batch``."""
    out: dict[str, Any] = {}
    seqs = {w.split("[]", 1)[0] for w in wanted if "[]" in w}
    for w in wanted:
        if "[]" in w:
            continue
        out[w] = _column([_getpath(m, w) for m in msgs])
    for seq in seqs:
        elems = [(i, k, e) for i, m in enumerate(msgs) for k, e in enumerate(_getpath(m, seq))]
        out[f"{seq}[]#msg"] = np.array([i for i, _, _ in elems], dtype=np.int64)
        out[f"{seq}[]#index"] = np.array([k for _, k, _ in elems], dtype=np.int64)
        for w in wanted:
            if w.startswith(f"{seq}[]."):
                sub = w[len(seq) + 3 :]
                out[w] = _column([_getpath(e, sub) for _, _, e in elems])
    return {k: Text.from_list(v) if isinstance(v, list) else v for k, v in out.items()}


def _column(vals: list[Any]) -> Any:
    """A list of str as is; numbers or equal-length arrays as an array; ragged as objects."""
    if vals and isinstance(vals[0], str):
        return vals
    try:
        return np.asarray(vals)
    except ValueError:
        out = np.empty(len(vals), dtype=object)
        out[:] = vals
        return out


def _getpath(obj: Any, path: str) -> Any:
    for part in path.split("."):
        obj = getattr(obj, part)
    return obj


# ----------------------------------------------------------------------------- pose topics


@dataclass(frozen=True)
class _Samples:
    """Pose samples of one body, in the order the bag yields them."""

    stamp_ns: np.ndarray  # header stamps
    record_ns: np.ndarray
    position: np.ndarray
    quaternion: np.ndarray  # w, x, y, z
    frames: Text  # header frame id of each sample
    children: Text  # child frame of each sample (empty categories when none)

    @staticmethod
    def concat(parts: list[_Samples]) -> _Samples:
        if len(parts) == 1:
            return parts[0]
        if not parts:
            empty = Text((), np.zeros(0, np.int64))
            return _Samples(np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, 3)),
                            np.zeros((0, 4)), empty, empty)  # fmt: skip
        return _Samples(
            np.concatenate([p.stamp_ns for p in parts]),
            np.concatenate([p.record_ns for p in parts]),
            np.concatenate([p.position for p in parts]),
            np.concatenate([p.quaternion for p in parts]),
            Text.concat([p.frames for p in parts]),
            Text.concat([p.children for p in parts]),
        )


def _pose_wanted(msgtype: str) -> tuple[list[str], str]:
    pos, rot = POSE_TYPES[msgtype]
    prefix = "transforms[]." if msgtype == "tf2_msgs/msg/TFMessage" else ""
    wanted = [prefix + s for s in STAMP] + [f"{prefix}header.frame_id"]
    wanted += [f"{pos}.{a}" for a in "xyz"] + [f"{rot}.{a}" for a in "wxyz"]
    if msgtype in CHILD_TYPES:
        wanted.append(f"{prefix}child_frame_id")
    return wanted, prefix


def _piece_samples(dec: _Decoded, msgtype: str, child: str | None, every: bool = False) -> _Samples:
    """The samples of one decoded piece; with ``child``, only that child frame's.

    For a TF topic without ``child`` there are none, unless ``every`` (all transforms).
    """
    fields = dec.fields
    pos, rot = POSE_TYPES[msgtype]
    _, prefix = _pose_wanted(msgtype)
    empty = Text(("",), np.zeros(dec.record_ns.shape[0], np.int64))
    children: Text = fields.get(f"{prefix}child_frame_id", empty)
    record = dec.record_ns
    sel: np.ndarray | slice = slice(None)
    if prefix:
        msg_idx = fields.get(f"{prefix[:-1]}#msg", np.zeros(0, np.int64))
        if every:
            sel = np.arange(msg_idx.shape[0])
        else:
            sel = np.flatnonzero(children.equals(child)) if child is not None else msg_idx[:0]
        record = record[msg_idx[sel]]
    elif child is not None and f"{prefix}child_frame_id" in fields:
        sel = np.flatnonzero(children.equals(child))
        record = record[sel]
    if record.shape[0] == 0:
        none = np.zeros(0, np.int64)
        return _Samples(
            none, record, np.zeros((0, 3)), np.zeros((0, 4)), Text((), none), children.take(none)
        )
    stamp = fields[prefix + STAMP[0]][sel].astype(np.int64)  # sec, then ns since the epoch
    stamp *= 1_000_000_000
    stamp += fields[prefix + STAMP[1]][sel]
    xyz = [fields[f"{pos}.{a}"][sel] for a in "xyz"]
    # own copies (the track takes them over): the decoded fields go with the piece
    position = np.empty((record.shape[0], 3))
    _put_columns(position, xyz)
    quaternion = np.empty((record.shape[0], 4))
    quaternion[:, 0] = fields[f"{rot}.w"][sel]
    _put_columns(quaternion[:, 1:], [fields[f"{rot}.{a}"][sel] for a in "xyz"])
    frames: Text = fields[f"{prefix}header.frame_id"]
    if isinstance(sel, slice):  # every message
        return _Samples(stamp, record, position, quaternion, frames, children)
    return _Samples(stamp, record, position, quaternion, frames.take(sel), children.take(sel))


def _adjacent(cols: list[np.ndarray]) -> np.ndarray | None:
    """(n, k) read-only view of ``cols`` when they are neighbouring columns of one array
    (the decoder's fields of one block are), else None."""
    c0 = cols[0]
    item = c0.dtype.itemsize
    ptr = [c.__array_interface__["data"][0] for c in cols]
    if (
        c0.ndim == 1
        and all(c.dtype == c0.dtype and c.shape == c0.shape and c.strides == c0.strides
                for c in cols)
        and all(p == ptr[0] + j * item for j, p in enumerate(ptr))
        and c0.strides[0] >= item * len(cols)
    ):  # fmt: skip
        return as_strided(c0, shape=(c0.shape[0], len(cols)), strides=(c0.strides[0], item),
                          writeable=False)  # fmt: skip
    return None


def _put_columns(out: np.ndarray, cols: list[np.ndarray]) -> None:
    """``out[:, j] = cols[j]``; in one row-wise copy when the columns are neighbouring
    columns of one array, else column by column."""
    view = _adjacent(cols)
    if view is not None:
        out[:] = view
        return
    for j, c in enumerate(cols):
        out[:, j] = c


def _split_body_topic(spec: str) -> tuple[str, str | None]:
    topic, sep, child = spec.partition("#")
    return topic, (child if sep else None)


def _check_time_source(path: Path, time_source: str) -> None:
    if time_source not in TIME_SOURCES:
        raise IngestError(path, f"time_source must be 'header' or 'record', got {time_source!r}")


def _check_topics(bag: Bag, wanted: Collection[str]) -> None:
    missing = [t for t in wanted if t not in bag.topics]
    if missing:
        have = ", ".join(f"{t} ({bag.topics[t].msgtype})" for t in sorted(bag.topics)) or "none"
        raise IngestError(
            bag.path,
            f"no topic {', '.join(missing)} in the bag; topics it has: {have}",
            key="bodies",
        )


def list_topics(path: Path) -> dict[str, str]:
    """Topic -> message type (ROS2 spelling, e.g. ``geometry_msgs/msg/PoseStamped``)."""
    with Bag(Path(path)) as bag:
        return {name: t.msgtype for name, t in sorted(bag.topics.items())}


def read_poses(
    path: Path,
    bodies: Mapping[str, str],
    time_source: str = "header",
    min_repeats: int = 3,
    frozen: str | Mapping[str, str] | None = None,
    frozen_where: str = "frozen_repeats",
) -> pd.DataFrame:
    """Pose table of the bodies ``bodies`` (name -> topic, or ``TOPIC#child_frame`` for TF).

    ``time_source`` "header" uses the messages' header stamps, "record" the bag's record
    times. Frozen repeats (``min_repeats`` or more bit-identical copies of a pose) are
    dropped as held samples or kept by each body's policy: ``frozen`` (one policy, or body
    -> policy, named ``frozen_where`` in the metadata), else the default of the topic's
    message type (:mod:`pipeline.ingest.held`: drop for PoseStamped and TransformStamped,
    keep for Odometry, tf and PoseWithCovarianceStamped). Metadata: source, storage,
    time_source, absolute_start (s since the epoch) and absolute_start_ns, per body its
    topic, type, frame ids, decoder and counts, and static_transforms (from /tf_static topics).
    """
    path = Path(path)
    _check_time_source(path, time_source)
    if not bodies:
        raise IngestError(path, "no bodies requested; give at least one NAME=TOPIC")
    specs = {name: _split_body_topic(spec) for name, spec in bodies.items()}
    with Bag(path) as bag:
        _check_topics(bag, {t for t, _ in specs.values()})
        for name, (topic, _) in specs.items():
            msgtype = bag.topics[topic].msgtype
            if msgtype not in POSE_TYPES:
                raise IngestError(
                    path,
                    f"topic {topic} (body {name}) has type {msgtype}, not a pose type; "
                    f"use one of: {', '.join(POSE_TYPES)}",
                )
            _check_layout(bag, msgtype, topic)
            if specs[name][1] is not None and msgtype not in CHILD_TYPES:
                raise IngestError(
                    path,
                    f"topic {topic} (body {name}) has type {msgtype}, which has no child "
                    f"frame; give the topic without '#{specs[name][1]}'",
                )
        statics = [
            t
            for t, info in bag.topics.items()
            if t.endswith("tf_static") and info.msgtype == "tf2_msgs/msg/TFMessage"
        ]
        by_topic: dict[str, list[tuple[str, str | None]]] = {}
        for name, (topic, child) in specs.items():
            by_topic.setdefault(topic, []).append((name, child))
        parts: dict[str, list[_Samples]] = {name: [] for name in specs}
        decoders: dict[str, set[str]] = {t: set() for t in by_topic}
        static_parts: list[_Samples] = []
        work = partial(_pose_piece, bag, by_topic, frozenset(statics))
        try:
            with (
                closing(bag.pieces(set(by_topic) | set(statics))) as pieces,
                closing(ordered_map(work, pieces)) as done,  # pieces decoded side by side
            ):
                for topic, decoder, named, static in done:
                    for name, got in named:
                        parts[name].append(got)
                        decoders[topic].add(decoder)
                    if static is not None:
                        static_parts.append(static)
        except BagCorrupt as err:
            raise IngestError(path, f"corrupt or truncated bag: {err}") from err
        storage = bag.storage
        msgtypes = {name: bag.topics[topic].msgtype for name, (topic, _) in specs.items()}
    samples = {name: _Samples.concat(parts.pop(name)) for name in specs}
    for name, (topic, child) in specs.items():
        _check_selection(path, samples[name], topic, child, msgtypes[name])
        if samples[name].stamp_ns.shape[0] == 0:  # a topic recorded without one message
            raise IngestError(path, f"topic {topic} (body {name}) holds no messages; check "
                                    "that its publisher ran while recording", key="bodies")
    stamps = {
        name: (s.stamp_ns if time_source == "header" else s.record_ns)
        for name, s in samples.items()
    }
    nonempty = [v for v in stamps.values() if v.size]
    if not nonempty:  # pragma: no cover - every body's topic holds messages by now
        raise IngestError(path, "the selected topics hold no messages")
    start_ns = int(min(int(v.min()) for v in nonempty))
    track = partial(_body_track, start_ns=start_ns, min_repeats=min_repeats)
    rules = {name: held_rule(frozen, name, msgtypes[name], frozen_where) for name in specs}
    # each body's samples are its own: the tracks take them over, side by side
    tracks = list(ordered_map(track, [(name, samples[name], stamps[name], rules[name])
                                      for name in specs]))
    bodies_meta: dict[str, dict[str, Any]] = {}
    for name, (topic, child) in specs.items():
        bodies_meta[name] = {
            "topic": topic,
            "child_frame": child,
            "msgtype": msgtypes[name],
            "frame_ids": sorted(samples[name].frames.used()),
            "decoder": "+".join(sorted(decoders[topic])) or "bulk",
        }
    del samples, stamps
    metadata = {
        "source": str(path),
        "storage": storage,
        "time_source": time_source,
        "absolute_start": start_ns / 1e9,
        "absolute_start_ns": start_ns,
        "bodies": bodies_meta,
        "static_transforms": _static_meta(_Samples.concat(static_parts)),
    }
    return pose_table(tracks, metadata)


def _body_track(
    body: tuple[str, _Samples, np.ndarray, HeldRule], start_ns: int, min_repeats: int
) -> BodyTrack:
    """The track of one body from its samples (name, samples, stamps ns, held-sample rule),
    in arrival order."""
    name, s, stamps, rule = body
    arrival = np.argsort(s.record_ns, kind="stable")
    order: np.ndarray | slice = slice(None) if np.all(arrival[1:] > arrival[:-1]) else arrival
    return track_from_stamps(
        name, stamps[order], s.position[order], s.quaternion[order], start_ns, min_repeats,
        copy=False,  # the samples are this body's own
        held=rule,
    )  # fmt: skip


def _pose_piece(
    bag: Bag,
    by_topic: Mapping[str, list[tuple[str, str | None]]],
    statics: frozenset[str],
    piece: Piece,
) -> tuple[str, str, list[tuple[str, _Samples]], _Samples | None]:
    """One piece decoded: (topic, decoder, [(body, its samples)], static transforms or None)."""
    msgtype = bag.topics[piece.topic].msgtype
    dec = _decode_piece(bag, piece, msgtype, _pose_wanted(msgtype)[0])
    named = [
        (name, _piece_samples(dec, msgtype, child)) for name, child in by_topic.get(piece.topic, [])
    ]
    static = _piece_samples(dec, msgtype, None, every=True) if piece.topic in statics else None
    return piece.topic, dec.decoder, named, static


def _check_selection(path: Path, s: _Samples, topic: str, child: str | None, msgtype: str) -> None:
    """Errors for a TF topic without child frame, or a child frame that never occurs."""
    present = ", ".join(sorted(set(s.children.categories) - {""})) or "none"
    if msgtype == "tf2_msgs/msg/TFMessage" and child is None:
        raise IngestError(
            path,
            f"topic {topic} carries tf2_msgs/TFMessage; name the body's child frame as "
            f"{topic}#CHILD (child frames present: {present})",
        )
    if child is not None and s.stamp_ns.shape[0] == 0 and s.children.categories:
        raise IngestError(
            path, f"no transform with child frame {child!r} on {topic} (child frames present: "
            f"{present})",
        )  # fmt: skip


def _check_layout(bag: Bag, msgtype: str, topic: str) -> None:
    """The message definition must have the pose fields we read, as float64."""
    try:
        paths = field_paths(bag.typestore, msgtype)
    except KeyError as err:
        raise IngestError(
            bag.path, f"topic {topic}: no definition of {msgtype} in the bag or the typestore"
        ) from err
    wanted, _ = _pose_wanted(msgtype)
    bad = [w for w in wanted if w not in paths or (
        paths[w] != "float64" and not w.endswith(("sec", "frame_id")))]  # fmt: skip
    if bad:
        raise IngestError(
            bag.path,
            f"topic {topic}: {msgtype} as defined in the bag lacks float64 fields "
            f"{', '.join(bad)}; it is not the standard message",
        )


def _static_meta(s: _Samples) -> list[dict[str, Any]]:
    """The static transforms (parent, child, stamp, translation m, rotation wxyz), as JSON."""
    parents, children = s.frames.values(), s.children.values()
    return [
        {
            "parent": parents[i],
            "child": children[i],
            "stamp_ns": int(s.stamp_ns[i]),
            "translation": [float(v) for v in s.position[i]],
            "rotation_wxyz": [float(v) for v in s.quaternion[i]],
        }
        for i in range(s.stamp_ns.shape[0])
    ]


# ----------------------------------------------------------------------------- arrays


def read_array_topic(
    path: Path, topic: str, time_source: str = "header"
) -> tuple[np.ndarray, np.ndarray, float]:
    """A std_msgs *MultiArray topic: (t s from its first stamp, values (n, k), absolute_start).

    Messages without a header (the std_msgs arrays have none) use the record time whatever
    ``time_source`` says. Duplicate and out-of-order stamps are dropped. Values as float64.
    """
    path = Path(path)
    _check_time_source(path, time_source)
    with Bag(path) as bag:
        _check_topics(bag, [topic])
        msgtype = bag.topics[topic].msgtype

        try:
            paths = field_paths(bag.typestore, msgtype)
        except KeyError as err:
            raise IngestError(path, f"topic {topic}: no definition of {msgtype}") from err
        if "data[]" not in paths:
            raise IngestError(
                path,
                f"topic {topic} has type {msgtype}, not an array type; "
                f"use one of: {', '.join(ARRAY_TYPES)}",
            )
        has_header = all(s in paths for s in STAMP)
        wanted = ["data"] + (list(STAMP) if has_header else [])
        stamp_parts, record_parts, value_parts = [], [], []
        try:
            for piece in bag.pieces([topic]):
                fields = _decode_piece(bag, piece, msgtype, wanted).fields
                data = fields["data"]
                if data.dtype == object or data.ndim != 2:
                    raise IngestError(
                        path, f"topic {topic}: the array length varies between messages"
                    )
                value_parts.append(data.astype(np.float64))
                record_parts.append(piece.record_ns)
                if time_source == "header" and has_header:
                    stamp_parts.append(
                        fields[STAMP[0]].astype(np.int64) * 1_000_000_000
                        + fields[STAMP[1]].astype(np.int64)
                    )
        except BagCorrupt as err:
            raise IngestError(path, f"corrupt or truncated bag: {err}") from err
    if not record_parts or sum(r.shape[0] for r in record_parts) == 0:
        raise IngestError(path, f"topic {topic} holds no messages")
    if len({v.shape[1] for v in value_parts}) > 1:
        raise IngestError(path, f"topic {topic}: the array length varies between messages")
    record = np.concatenate(record_parts)
    stamps = np.concatenate(stamp_parts) if stamp_parts else record
    values = np.concatenate(value_parts)
    order = np.argsort(record, kind="stable")
    stamps, values = stamps[order], values[order]
    start_ns = int(stamps.min())
    keep, _, _ = drop_unordered(stamps)
    t = (stamps[keep] - start_ns).astype(np.float64) / 1e9
    return t, values[keep], start_ns / 1e9
