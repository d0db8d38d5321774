"""Write pose recordings as ROS bags (synthetic campaigns, tests, benchmarks).

Messages are built and serialised by rosbags' own typestores and writers, so a bag
written here is what a ROS recorder would give for the same messages.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Writer2
from rosbags.rosbag2.enums import CompressionFormat, CompressionMode
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

KINDS = ("ros1", "sqlite3", "mcap")
COMPRESSIONS = {
    "ros1": (None, "bz2", "lz4"),
    "sqlite3": (None, "file", "message"),
    "mcap": (None, "file", "message", "storage"),
}
TF_MSG = "geometry_msgs/TransformStamped[] transforms"


@dataclass(frozen=True)
class PoseStream:
    """One pose topic to write.

    Attributes:
        topic: topic name.
        stamp_ns: (n,) int64 header stamps, ns since the epoch.
        position: (n, 3) m.
        quaternion: (n, 4) [w, x, y, z].
        record_ns: (n,) int64 record times (default: the stamps).
        frame_id: header frame id.
        child_frame_id: child frame (TransformStamped, Odometry, TFMessage).
    """

    topic: str
    stamp_ns: np.ndarray
    position: np.ndarray
    quaternion: np.ndarray
    record_ns: np.ndarray | None = None
    frame_id: str = "world"
    child_frame_id: str = "body"


def typestore_for(kind: str) -> Any:
    """The typestore rosbags would use for ``kind`` (ROS1 noetic + tf2_msgs, or ROS2)."""
    if kind == "ros1":
        store = get_typestore(Stores.ROS1_NOETIC)
        store.register(get_types_from_msg(TF_MSG, "tf2_msgs/msg/TFMessage"))
        return store
    return get_typestore(Stores.ROS2_HUMBLE)


def pose_message(store: Any, msgtype: str, s: PoseStream, i: int, kind: str) -> Any:
    """Message ``i`` of stream ``s`` as a rosbags message object."""
    t = store.types
    sec, nsec = divmod(int(s.stamp_ns[i]), 1_000_000_000)
    stamp = t["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec)
    hkw = {"seq": i} if kind == "ros1" else {}
    header = t["std_msgs/msg/Header"](stamp=stamp, frame_id=s.frame_id, **hkw)
    x, y, z = (float(v) for v in s.position[i])
    qw, qx, qy, qz = (float(v) for v in s.quaternion[i])
    point = t["geometry_msgs/msg/Point"](x=x, y=y, z=z)
    quat = t["geometry_msgs/msg/Quaternion"](x=qx, y=qy, z=qz, w=qw)
    pose = t["geometry_msgs/msg/Pose"](position=point, orientation=quat)
    cov = np.arange(36, dtype=np.float64) * 1e-3
    short = msgtype.rsplit("/", 1)[-1]
    if short == "PoseStamped":
        return t[msgtype](header=header, pose=pose)
    if short == "PoseWithCovarianceStamped":
        pwc = t["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=cov)
        return t[msgtype](header=header, pose=pwc)
    if short == "Odometry":
        pwc = t["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=cov)
        vec = t["geometry_msgs/msg/Vector3"]
        twist = t["geometry_msgs/msg/Twist"](linear=vec(x=0.1, y=0.2, z=0.3),
                                             angular=vec(x=0.0, y=0.0, z=0.5))  # fmt: skip
        twc = t["geometry_msgs/msg/TwistWithCovariance"](twist=twist, covariance=cov)
        return t[msgtype](header=header, child_frame_id=s.child_frame_id, pose=pwc, twist=twc)
    vec = t["geometry_msgs/msg/Vector3"](x=x, y=y, z=z)
    transform = t["geometry_msgs/msg/Transform"](translation=vec, rotation=quat)
    ts = t["geometry_msgs/msg/TransformStamped"](
        header=header, child_frame_id=s.child_frame_id, transform=transform
    )
    if short == "TransformStamped":
        return ts
    if short == "TFMessage":
        return t[msgtype](transforms=[ts])
    raise ValueError(f"unsupported message type {msgtype}")


def write_bag(
    path: Path,
    kind: str,
    streams: Sequence[PoseStream],
    msgtype: str = "geometry_msgs/msg/PoseStamped",
    compression: str | None = None,
    extra: Mapping[str, tuple[str, Sequence[tuple[int, Any]]]] | None = None,
    chunk_bytes: int | None = None,
) -> Path:
    """Write ``streams`` (interleaved by record time) as a bag of ``kind``.

    Args:
        path: the .bag file (ros1) or the bag folder (sqlite3, mcap) to create.
        kind: "ros1", "sqlite3" or "mcap".
        streams: pose topics, all of type ``msgtype``.
        compression: ros1 "bz2"/"lz4"; ros2 "file"/"message" (zstd); mcap also "storage".
        extra: further topics, topic -> (msgtype, [(record_ns, message object), ...]).
        chunk_bytes: ROS1 chunk size threshold (rosbags' default 1 MiB).

    Returns:
        ``path``.
    """
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {KINDS}, got {kind!r}")
    if compression not in COMPRESSIONS[kind]:
        raise ValueError(f"compression for {kind} must be one of {COMPRESSIONS[kind]}")
    store = typestore_for(kind)
    events: list[tuple[int, int, str, Any]] = []
    for k, s in enumerate(streams):
        rec = s.stamp_ns if s.record_ns is None else s.record_ns
        for i in range(s.stamp_ns.shape[0]):
            events.append((int(rec[i]), k, s.topic, pose_message(store, msgtype, s, i, kind)))
    types = {s.topic: msgtype for s in streams}
    for topic, (mtype, items) in (extra or {}).items():
        types[topic] = mtype
        events.extend((int(r), len(streams), topic, m) for r, m in items)
    events.sort(key=lambda e: (e[0], e[1]))
    if kind == "ros1":
        writer1 = Writer1(path)
        if chunk_bytes is not None:
            writer1.chunk_threshold = chunk_bytes
        if compression:
            writer1.set_compression(Writer1.CompressionFormat[compression.upper()])
        with writer1:
            conns = {
                tp: writer1.add_connection(tp, mt, typestore=store) for tp, mt in types.items()
            }
            for rec_ns, _, topic, msg in events:
                writer1.write(conns[topic], rec_ns, store.serialize_ros1(msg, types[topic]))
        return path
    plugin = StoragePlugin.SQLITE3 if kind == "sqlite3" else StoragePlugin.MCAP
    writer2 = Writer2(path, version=9, storage_plugin=plugin)
    if compression:
        writer2.set_compression(CompressionMode[compression.upper()], CompressionFormat.ZSTD)
    with writer2:
        conns = {tp: writer2.add_connection(tp, mt, typestore=store) for tp, mt in types.items()}
        for rec_ns, _, topic, msg in events:
            writer2.write(conns[topic], rec_ns, store.serialize_cdr(msg, types[topic]))
    return path
