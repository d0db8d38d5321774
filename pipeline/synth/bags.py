"""Write motion-capture and PWM streams as ROS1 and ROS2 bags (rosbags' writers).

A pose stream is what a Qualisys ROS driver publishes for one rigid body:
``geometry_msgs/PoseStamped`` with the capture time in the header and the bag's record
time a little later. Samples with NaN fields are written as NaN (the driver publishing an
untracked body); samples the caller leaves out are simply not in the bag (lost tracking).
The writers add no wall-clock data, so the same streams give byte-identical bags.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from pipeline.synth.config import SynthError

if TYPE_CHECKING:  # rosbags is imported when a bag is written
    from rosbags.typesys.store import Typestore

POSE_TYPE = "geometry_msgs/msg/PoseStamped"
ARRAY_TYPE = "std_msgs/msg/Float32MultiArray"
CALLERID = "/qualisys"


@dataclass(frozen=True, eq=False)
class PoseStream:
    """Poses of one tracked body as published.

    Attributes:
        topic: ROS topic, e.g. ``/qualisys/A/pose``.
        stamp_ns: header stamps, ns since the epoch, (n,).
        record_ns: bag record times, ns since the epoch, (n,).
        position: x, y, z in the tracking frame, m, (n, 3).
        quaternion: w, x, y, z (tracking frame <- body), (n, 4).
        frame_id: the header's frame id.
    """

    topic: str
    stamp_ns: NDArray[np.int64]
    record_ns: NDArray[np.int64]
    position: NDArray[np.float64]
    quaternion: NDArray[np.float64]
    frame_id: str = "mocap"

    def __post_init__(self) -> None:
        n = len(self.stamp_ns)
        if (len(self.record_ns) != n or np.shape(self.position) != (n, 3)
                or np.shape(self.quaternion) != (n, 4)):
            raise SynthError(self.topic, "stamps, record times, positions and quaternions "
                             "must have the same number of samples")


@dataclass(frozen=True, eq=False)
class ArrayStream:
    """A ``std_msgs/Float32MultiArray`` stream (e.g. PWM commands, us).

    Attributes:
        topic: ROS topic.
        record_ns: bag record times, ns since the epoch, (n,).
        values: one row per message, (n, k).
        label: the layout's dimension label.
    """

    topic: str
    record_ns: NDArray[np.int64]
    values: NDArray[np.float64]
    label: str = "thrusters"


@functools.cache
def _typestore(ros: int) -> Typestore:
    """rosbags' typestore of ROS1 Noetic or ROS2 Humble (built once)."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS1_NOETIC if ros == 1 else Stores.ROS2_HUMBLE)


def _pose_messages(ts: Typestore, stream: PoseStream, ros: int) -> list[tuple[int, bytes]]:
    """(record time, serialised PoseStamped) of every sample, by rosbags' typestore."""
    PoseStamped = ts.types[POSE_TYPE]
    Header = ts.types["std_msgs/msg/Header"]
    Time = ts.types["builtin_interfaces/msg/Time"]
    Pose = ts.types["geometry_msgs/msg/Pose"]
    Point = ts.types["geometry_msgs/msg/Point"]
    Quaternion = ts.types["geometry_msgs/msg/Quaternion"]
    serialize = ts.serialize_ros1 if ros == 1 else ts.serialize_cdr
    out = []
    pos = np.asarray(stream.position, dtype=float).tolist()
    quat = np.asarray(stream.quaternion, dtype=float).tolist()
    for i, (stamp, rec) in enumerate(zip(stream.stamp_ns.tolist(), stream.record_ns.tolist(),
                                         strict=True)):
        x, y, z = pos[i]
        qw, qx, qy, qz = quat[i]
        time = Time(sec=stamp // 1_000_000_000, nanosec=stamp % 1_000_000_000)
        header = (Header(seq=i, stamp=time, frame_id=stream.frame_id) if ros == 1
                  else Header(stamp=time, frame_id=stream.frame_id))
        msg = PoseStamped(header=header, pose=Pose(
            position=Point(x=x, y=y, z=z), orientation=Quaternion(x=qx, y=qy, z=qz, w=qw)))
        out.append((rec, bytes(serialize(msg, POSE_TYPE))))
    return out


def _array_messages(ts: Typestore, stream: ArrayStream) -> list[tuple[int, bytes]]:
    Msg = ts.types[ARRAY_TYPE]
    Layout = ts.types["std_msgs/msg/MultiArrayLayout"]
    Dim = ts.types["std_msgs/msg/MultiArrayDimension"]
    values = np.asarray(stream.values, dtype=np.float32)
    k = values.shape[1]
    layout = Layout(dim=[Dim(label=stream.label, size=k, stride=k)], data_offset=0)
    return [(rec, bytes(ts.serialize_cdr(Msg(layout=layout, data=row), ARRAY_TYPE)))
            for rec, row in zip(stream.record_ns.tolist(), values, strict=True)]


def _merged(per_topic: Sequence[list[tuple[int, bytes]]]) -> list[tuple[int, int, bytes]]:
    """All messages as (record time, connection index, data), in record-time order."""
    items = [(rec, c, data) for c, msgs in enumerate(per_topic) for rec, data in msgs]
    items.sort(key=lambda m: (m[0], m[1]))
    return items


def write_ros1_bag(path: Path, poses: Sequence[PoseStream], *, compression: str | None = "lz4"
                   ) -> None:
    """Write a ROS1 bag (format 2.0) with one PoseStamped topic per stream.

    Args:
        path: the ``.bag`` file to create (must not exist).
        poses: the pose streams, one topic each.
        compression: chunk compression, ``"lz4"``, ``"bz2"`` or None (as ``rosbag record
            --lz4``; rosbags and rosbag read all three).
    """
    from rosbags.rosbag1 import Writer

    ts = _typestore(1)
    writer = Writer(path)
    if compression is not None:
        writer.set_compression(Writer.CompressionFormat[compression.upper()])
    with writer:
        conns = [writer.add_connection(s.topic, POSE_TYPE, typestore=ts, callerid=CALLERID)
                 for s in poses]
        for rec, c, data in _merged([_pose_messages(ts, s, 1) for s in poses]):
            writer.write(conns[c], rec, data)


def write_ros2_bag(path: Path, poses: Sequence[PoseStream], arrays: Sequence[ArrayStream] = (),
                   *, storage: str = "mcap") -> None:
    """Write a ROS2 bag folder (rosbag2 format 9) with PoseStamped and Float32MultiArray topics.

    Args:
        path: the bag folder to create (must not exist); holds ``metadata.yaml`` and
            ``<name>.mcap`` or ``<name>.db3``.
        poses: the pose streams.
        arrays: the array streams (e.g. the PWM commands).
        storage: ``"mcap"`` or ``"sqlite3"``.
    """
    from rosbags.rosbag2 import StoragePlugin, Writer

    plugins = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}
    if storage not in plugins:
        raise SynthError(path, f"unknown ROS2 storage {storage!r}; use mcap or sqlite3")
    ts = _typestore(2)
    with Writer(path, version=9, storage_plugin=plugins[storage]) as writer:
        conns = [writer.add_connection(s.topic, POSE_TYPE, typestore=ts) for s in poses]
        conns += [writer.add_connection(a.topic, ARRAY_TYPE, typestore=ts) for a in arrays]
        msgs = [_pose_messages(ts, s, 2) for s in poses] + [_array_messages(ts, a) for a in arrays]
        for rec, c, data in _merged(msgs):
            writer.write(conns[c], rec, data)
