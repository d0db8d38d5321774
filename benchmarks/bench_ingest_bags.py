"""Bag ingest speed: rosbags per-message deserialisation vs the bulk reader vs Parquet.

A 600 s, 250 Hz, 2-body geometry_msgs/PoseStamped recording (300,000 messages) is written
as ROS1 .bag, ROS2 sqlite3 and ROS2 mcap (cached under benchmarks/results/), then read, in
one run and side by side, three ways:

- rosbags: AnyReader, ``deserialize`` of every message, fields gathered into arrays;
- bulk:    ``pipeline.ingest.bags.read_poses`` (bulk raw fetch + vectorised decode + pose table),
           on the usable cores (topics fetched and decoded side by side, as pyarrow reads
           Parquet on them) and, for comparison, in one thread (``RECONFLAB_THREADS=1``);
- parquet: ``pandas.read_parquet`` of the same pose table.

Also the peak traced memory (tracemalloc) of the bulk read relative to the size of the
decoded table. (Uncompressed ROS1 and mcap chunks are read through a memory map: those
page-cache pages are not Python allocations and tracemalloc does not count them.)

Targets: bulk >= 10x faster than rosbags, within 5x of Parquet, memory
peak < 3x the decoded arrays.

The table, the date and the load average before/after go to stdout and to
benchmarks/results/bench_ingest_bags.json.

Run: .venv/bin/python benchmarks/bench_ingest_bags.py [--repeat N]
"""

from __future__ import annotations

import argparse
import datetime as dt
import gc
import os
import time
import tracemalloc
from pathlib import Path

import numpy as np
import pandas as pd
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from pipeline.core.io import Provenance, write_json
from pipeline.core.threads import THREADS_VARIABLE, usable_cpus
from pipeline.ingest.bag_write import PoseStream, write_bag
from pipeline.ingest.bags import read_poses

RESULTS = Path(__file__).resolve().parent / "results" / "ingest_bags"
DURATION_S = 600.0
RATE_HZ = 250.0
BODIES = {"A": "/mocap/A/pose", "B": "/mocap/B/pose"}
START_NS = 1_700_000_000_000_000_000


def streams() -> list[PoseStream]:
    """Two bodies on a slow circle, sharing the mocap frame stamps."""
    n = int(DURATION_S * RATE_HZ)
    stamp = START_NS + np.round(np.arange(n) * 1e9 / RATE_HZ).astype(np.int64)
    t = np.arange(n) / RATE_HZ
    out = []
    for k, topic in enumerate(BODIES.values()):
        yaw = 0.1 * t + k
        pos = np.stack([np.cos(yaw), np.sin(yaw), 0.5 + 0.01 * np.sin(t)], axis=1)
        quat = np.stack([np.cos(yaw / 2), 0 * yaw, 0 * yaw, np.sin(yaw / 2)], axis=1)
        out.append(PoseStream(topic, stamp, pos, quat, stamp + 2_000_000, frame_id="world"))
    return out


def ensure_bags() -> dict[str, Path]:
    """The three recordings, written once and cached."""
    RESULTS.mkdir(parents=True, exist_ok=True)
    paths = {
        "ROS1 .bag": RESULTS / "poses.bag",
        "ROS2 sqlite3": RESULTS / "poses_sqlite3",
        "ROS2 mcap": RESULTS / "poses_mcap",
    }
    kinds = {"ROS1 .bag": "ros1", "ROS2 sqlite3": "sqlite3", "ROS2 mcap": "mcap"}
    data = None
    for label, path in paths.items():
        if not path.exists():
            data = data or streams()
            tmp = path.with_name(path.name + ".tmp")
            if tmp.exists():
                import shutil

                shutil.rmtree(tmp) if tmp.is_dir() else tmp.unlink()
            write_bag(tmp, kinds[label], data)
            tmp.rename(path)
    return paths


def rosbags_per_message(path: Path) -> dict[str, np.ndarray]:
    """The straightforward rosbags route: one message object per message."""
    default = get_typestore(Stores.ROS2_HUMBLE)
    cols: dict[str, list[list[float]]] = {name: [] for name in BODIES}
    name_of = {topic: name for name, topic in BODIES.items()}
    with AnyReader([path], default_typestore=default) as reader:
        conns = [c for c in reader.connections if c.topic in name_of]
        for conn, _, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            p, q, s = msg.pose.position, msg.pose.orientation, msg.header.stamp
            cols[name_of[conn.topic]].append(
                [s.sec + s.nanosec * 1e-9, p.x, p.y, p.z, q.w, q.x, q.y, q.z]
            )
    return {name: np.asarray(rows) for name, rows in cols.items()}


def best_of(fn, repeat: int) -> tuple[float, object]:
    best = np.inf
    result = None
    for _ in range(repeat):
        gc.collect()
        t0 = time.perf_counter()
        result = fn()
        best = min(best, time.perf_counter() - t0)
    return best, result


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5, help="best of N for bulk/parquet")
    args = parser.parse_args()
    started = dt.datetime.now(dt.UTC)
    load_before = os.getloadavg()
    paths = ensure_bags()
    rows = []
    for label, path in paths.items():
        t_ros, ref = best_of(lambda p=path: rosbags_per_message(p), 1)
        df = read_poses(path, BODIES)
        # the two routes must agree before their speed is worth comparing
        for name, arr in ref.items():
            np.testing.assert_array_equal(df[f"{name}.x"].to_numpy(), arr[:, 1])
            np.testing.assert_array_equal(df[f"{name}.qz"].to_numpy(), arr[:, 7])
        pq = RESULTS / f"{path.name}.parquet"
        plain = pd.DataFrame(df)
        plain.attrs = {}
        plain.to_parquet(pq)
        # bulk (on every usable core, and in one thread) and parquet timed alternately, best
        # of N each: the machine's load drifts
        t_bulk = t_one = t_pq = np.inf
        for _ in range(args.repeat):
            t_bulk = min(t_bulk, best_of(lambda p=path: read_poses(p, BODIES), 1)[0])
            t_pq = min(t_pq, best_of(lambda p=pq: pd.read_parquet(p), 1)[0])
            os.environ[THREADS_VARIABLE] = "1"
            try:
                t_one = min(t_one, best_of(lambda p=path: read_poses(p, BODIES), 1)[0])
            finally:
                os.environ.pop(THREADS_VARIABLE)
        decoded = int(df.memory_usage(index=False, deep=True).sum())
        del df
        gc.collect()
        tracemalloc.start()
        df2 = read_poses(path, BODIES)
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        del df2
        n = sum(len(v) for v in ref.values())
        rows.append((label, n, t_ros, t_bulk, t_one, t_pq, peak, decoded))
    print(f"bag ingest: {DURATION_S:.0f} s x {RATE_HZ:.0f} Hz x {len(BODIES)} bodies, PoseStamped")
    print(f"bulk on {usable_cpus()} threads; '1 thread': the same with {THREADS_VARIABLE}=1")
    head = (
        f"{'format':<14}{'messages':>9}{'rosbags s':>11}{'bulk s':>9}{'1 thread s':>11}"
        f"{'parquet s':>11}{'rosbags/bulk':>14}{'bulk/parquet':>14}{'1 thread/pq':>13}"
        f"{'peak MB':>9}{'table MB':>10}{'peak/table':>12}"
    )
    print(head)
    print("-" * len(head))
    for label, n, t_ros, t_bulk, t_one, t_pq, peak, decoded in rows:
        print(
            f"{label:<14}{n:>9}{t_ros:>11.3f}{t_bulk:>9.3f}{t_one:>11.3f}{t_pq:>11.4f}"
            f"{t_ros / t_bulk:>13.1f}x{t_bulk / t_pq:>13.1f}x{t_one / t_pq:>12.1f}x"
            f"{peak / 1e6:>9.1f}{decoded / 1e6:>10.1f}{peak / decoded:>11.2f}x"
        )
    print("targets: rosbags/bulk >= 10x, bulk/parquet <= 5x, peak/table < 3x")
    load_after = os.getloadavg()
    print(
        f"{started.isoformat(timespec='minutes')}, load average (1/5/15 min) "
        f"{'/'.join(f'{v:.2f}' for v in load_before)} before, "
        f"{'/'.join(f'{v:.2f}' for v in load_after)} after; best of {args.repeat}"
    )
    document = {
        "started_utc": started.isoformat(timespec="seconds"),
        "load_average_before": load_before,
        "load_average_after": load_after,
        "threads": usable_cpus(),
        "rows": [
            {
                "format": label,
                "messages": n,
                "rosbags_s": t_ros,
                "bulk_s": t_bulk,
                "bulk_one_thread_s": t_one,
                "parquet_s": t_pq,
                "rosbags_over_bulk": t_ros / t_bulk,
                "bulk_over_parquet": t_bulk / t_pq,
                "peak_bytes": peak,
                "table_bytes": decoded,
            }
            for label, n, t_ros, t_bulk, t_one, t_pq, peak, decoded in rows
        ],
    }
    out = RESULTS.parent / "bench_ingest_bags.json"
    write_json(out, document, Provenance("bench_ingest_bags", parameters={"repeat": args.repeat}),
               kind="benchmark")
    print(f"results: {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
