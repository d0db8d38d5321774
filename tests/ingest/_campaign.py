"""A small campaign on disk for the ingest/filter tests: a ROS1 bag with two bodies and a
PWM array topic, a QTM export, a plain-CSV mocap file and a load-cell log."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from model.rotation import quat_from_rpy, rotation_matrix
from pipeline.ingest.bag_write import PoseStream, typestore_for, write_bag

START_NS = 1_700_000_000_000_000_000
PWM_DELAY_S = 0.5

MANIFEST = """
[vehicles.std]
params = "v.toml"

[filter]
mocap_cutoff_hz = 5.0
loadcell_cutoff_hz = 2.0
mean_window_s = 0.5
max_gap_s = 0.2

[loadcell]
cells = ["c1", "c2"]
units = "N"
time_column = "time"
pwm_column = "pwm"
rating_kg = 18.0
resolution_n = 0.005

[runs.hydro]
kind = "hydrodynamic"
files = ["hydro.bag"]
scenario = "s.toml"
bodies = { A = "/A/pose", B = "/B/pose" }
pwm_topic = "/pwm"
pwm_channels = ["A.T1", "B.T1"]

[runs.qtm]
kind = "hydrostatic"
files = ["run.tsv"]
scenario = "s.toml"
bodies = { A = "Module A" }

[runs.csvrun]
kind = "hydrostatic"
files = ["pose.csv"]
scenario = "s.toml"
bodies = { A = "rov" }

[runs.csvrun.csv]
time_column = "time"
position_unit = "mm"

[runs.thrust]
kind = "thrust"
vehicle = "std"
files = ["thrust.csv"]

[runs.thrust.filter]
mean_window_s = 0.25
"""


def body_motion(n: int, fs: float, phase: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    t = np.arange(n) / fs
    pos = np.column_stack([np.sin(t + phase), np.cos(t), 1.0 + 0.1 * t])
    q = quat_from_rpy(0.3 * np.sin(2 * t + phase), 0.1 * np.cos(t), 0.5 * t)
    return t, pos, q


def write_hydro_bag(path: Path, n: int = 500, fs: float = 100.0) -> dict[str, np.ndarray]:
    stamps = START_NS + np.round(np.arange(n) / fs * 1e9).astype(np.int64)
    streams, truth = [], {}
    for name, phase in (("A", 0.0), ("B", 1.0)):
        _, pos, q = body_motion(n, fs, phase)
        streams.append(PoseStream(f"/{name}/pose", stamps, pos, q))
        truth[name] = pos
    store = typestore_for("ros1")
    arr = store.types["std_msgs/msg/Float32MultiArray"]
    layout = store.types["std_msgs/msg/MultiArrayLayout"](dim=[], data_offset=0)
    items = []
    for k in range(40):
        rec = START_NS + int((PWM_DELAY_S + 0.1 * k) * 1e9)
        items.append((rec, arr(layout=layout,
                               data=np.array([1500 + k, 1500 - k], dtype=np.float32))))
    write_bag(path, "ros1", streams,
              extra={"/pwm": ("std_msgs/msg/Float32MultiArray", items)})
    return truth


def write_qtm(path: Path, n: int = 400, fs: float = 100.0) -> np.ndarray:
    _, pos, q = body_motion(n, fs, 0.0)
    rot = rotation_matrix(q).transpose(0, 2, 1).reshape(n, 9)
    lines = [f"NO_OF_FRAMES\t{n}", "NO_OF_CAMERAS\t6", "NO_OF_BODIES\t1", f"FREQUENCY\t{fs:g}",
             "NO_OF_ANALOG\t0", "ANALOG_FREQUENCY\t0", "DESCRIPTION\t--",
             "TIME_STAMP\t2024-03-05, 10:20:30\t1.0", "DATA_INCLUDED\t6D",
             "BODY_NAMES\tModule A",
             "\t".join(["Frame", "Time", "Module A X", "Y", "Z", "Residual",
                        *[f"Rot[{i}]" for i in range(9)]]) + "\t"]
    for k in range(n):
        vals = [*(pos[k] * 1000), 1.0, *rot[k]]
        lines.append("\t".join([str(k + 1), f"{k / fs:.5f}", *(f"{v:.7f}" for v in vals)]) + "\t")
    path.write_text("\n".join(lines) + "\n")
    return pos


def write_pose_csv(path: Path, n: int = 400, fs: float = 100.0) -> np.ndarray:
    t, pos, q = body_motion(n, fs, 0.0)
    cols = {"time": 50.0 + t}
    for i, c in enumerate("xyz"):
        cols[f"rov.{c}"] = pos[:, i] * 1000.0
    for i, c in enumerate(("qw", "qx", "qy", "qz")):
        cols[f"rov.{c}"] = q[:, i]
    pd.DataFrame(cols).to_csv(path, index=False)
    return pos


def write_thrust_log(path: Path, n: int = 3000, fs: float = 200.0) -> None:
    rng = np.random.default_rng(0)
    t = np.arange(n) / fs
    pwm = np.where(t < 5, 1500.0, 1580.0)
    f = np.where(t < 5, 0.0, 2.0)
    pd.DataFrame({"time": t, "pwm": pwm,
                  "c1": 0.3 + 0.6 * f + 0.01 * rng.standard_normal(n),
                  "c2": -0.2 + 0.4 * f + 0.01 * rng.standard_normal(n)}).to_csv(path, index=False)


def make_campaign(root: Path) -> Path:
    """Write the campaign under ``root``; returns the manifest."""
    root.mkdir(parents=True, exist_ok=True)
    (root / "v.toml").write_text("name = 'std'\n")
    (root / "s.toml").write_text("duration = 1.0\n")
    write_hydro_bag(root / "hydro.bag")
    write_qtm(root / "run.tsv")
    write_pose_csv(root / "pose.csv")
    write_thrust_log(root / "thrust.csv")
    manifest = root / "campaign.toml"
    manifest.write_text(MANIFEST)
    return manifest
