"""The hostile corpus's base campaign and its mutations (tests/hostile/test_hostile.py).

Good files are written by the project's own writers (pipeline/ingest/bag_write.py for the
bags, pipeline/synth/loadcell.py for the load-cell log) or in the documented formats (QTM
6DOF TSV, plain-CSV pose); each hostile case is a small mutation of one of them: an empty,
truncated or corrupt copy, a header changed, a manifest key pointed somewhere wrong.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np

from model.rotation import quat_from_rpy, rotation_matrix
from pipeline.ingest.bag_write import PoseStream, write_bag
from pipeline.synth.loadcell import (
    LoadCellRig,
    TrueThrust,
    cell_counts,
    loadcell_csv,
    staircase,
    staircase_levels,
)

START_NS = 1_700_000_000_000_000_000
RATE_HZ = 50.0
N = 500  # 10 s at 50 Hz
PWM_MSG = "geometry_msgs/msg/PoseStamped"


def motion(n: int = N, fs: float = RATE_HZ, phase: float = 0.0):
    """Sample times (s), positions (m) and quaternions of a slow, smooth motion."""
    t = np.arange(n) / fs
    pos = np.column_stack([0.2 * np.sin(0.5 * t + phase), 0.1 * np.cos(0.4 * t), 1.0 + 0.01 * t])
    q = quat_from_rpy(0.3 * np.sin(0.6 * t + phase), 0.1 * np.cos(0.3 * t), 0.2 * t)
    return t, pos, q


def streams(topics=("/A/pose", "/B/pose")) -> list[PoseStream]:
    stamps = START_NS + np.round(np.arange(N) / RATE_HZ * 1e9).astype(np.int64)
    out = []
    for k, topic in enumerate(topics):
        _, pos, q = motion(phase=float(k))
        out.append(PoseStream(topic, stamps, pos, q))
    return out


def write_bags(root: Path) -> None:
    """ok.bag (ROS1), ok_db3/ (ROS2 sqlite3), ok_mcap/ (ROS2 mcap), and a ROS1 bag whose
    /B/pose topic is declared but holds no message."""
    write_bag(root / "ok.bag", "ros1", streams())
    write_bag(root / "ok_db3", "sqlite3", streams())
    write_bag(root / "ok_mcap", "mcap", streams())
    write_bag(root / "silent.bag", "ros1", streams(("/A/pose",)),
              extra={"/B/pose": (PWM_MSG, [])})


QTM_HEADER = ["NO_OF_FRAMES\t{n}", "NO_OF_CAMERAS\t6", "NO_OF_BODIES\t1", "FREQUENCY\t{fs:g}",
              "NO_OF_ANALOG\t0", "ANALOG_FREQUENCY\t0", "DESCRIPTION\t--",
              "TIME_STAMP\t2024-03-05, 10:20:30\t1.0", "DATA_INCLUDED\t6D",
              "BODY_NAMES\trov"]


def qtm_text(n: int = N, fs: float = RATE_HZ) -> str:
    """A QTM 6DOF TSV export of one body `rov` (mm, rotation matrix)."""
    _, pos, q = motion(n, fs)
    rot = rotation_matrix(q).transpose(0, 2, 1).reshape(n, 9)
    lines = [h.format(n=n, fs=fs) for h in QTM_HEADER]
    lines.append("\t".join(["Frame", "Time", "rov X", "Y", "Z", "Residual",
                            *[f"Rot[{i}]" for i in range(9)]]) + "\t")
    for k in range(n):
        vals = [*(pos[k] * 1000), 1.0, *rot[k]]
        lines.append("\t".join([str(k + 1), f"{k / fs:.5f}", *(f"{v:.7f}" for v in vals)]) + "\t")
    return "\n".join(lines) + "\n"


def pose_csv_text(nan: bool = False) -> str:
    """A plain-CSV pose file of one body `rov` (columns `time`, `rov.x` .. `rov.qz`)."""
    t, pos, q = motion()
    lines = ["time,rov.x,rov.y,rov.z,rov.qw,rov.qx,rov.qy,rov.qz"]
    for k in range(N):
        vals = ["nan"] * 7 if nan else [f"{v:.6f}" for v in (*pos[k], *q[k])]
        lines.append(",".join([f"{t[k]:.3f}", *vals]))
    return "\n".join(lines) + "\n"


def loadcell_text(levels: list[float] | None = None, dwell_s: float = 6.0) -> str:
    """A three-cell load-cell log (counts) of a forward staircase after a 3 s tare."""
    rig = LoadCellRig(scale_n=0.01, shares=(0.4, 0.35, 0.25), zero_counts=(10.0, 5.0, 0.0),
                      tare_n=(1.0, 0.5, 0.2), noise_counts=20.0, noise_rel=0.0, lag_s=0.1,
                      rate_hz=100.0)
    curve = TrueThrust(K_L=0.02, K_Q=2e-4, K_L_reverse=0.02, K_Q_reverse=2e-4)
    lv = staircase_levels(1540.0, 1700.0, 40.0) if levels is None else levels
    t, pwm = staircase(lv, 3.0, dwell_s, rig.rate_hz)
    _, counts = cell_counts(pwm, curve, rig, np.random.default_rng(5))
    return loadcell_csv(t, pwm, counts)


BASE_MANIFEST = """\
[vehicles.std]
params = "std.toml"

[vehicles.gone]
params = "gone_vehicle.toml"

[filter]
mocap_cutoff_hz = 5.0
loadcell_cutoff_hz = 2.0
mean_window_s = 0.2
max_gap_s = 0.2

[loadcell]
cells = ["cell_1", "cell_2", "cell_3"]
units = "counts"
scale = [0.01, 0.01, 0.01]
offset = [10.0, 5.0, 0.0]
sample_rate_hz = 100.0
time_column = "t"
pwm_column = "pwm"
rating_kg = 18.0
resolution_n = 0.01
tare_s = 3.0

[fit]
min_dwell_s = 2.0
"""


def measurement(name: str, file: str, bodies: str = '{ A = "/A/pose", B = "/B/pose" }',
                extra: str = "") -> str:
    """A `kind = "measurement"` run table."""
    return (f'\n[runs.{toml_key(name)}]\nkind = "measurement"\nfiles = ["{file}"]\n'
            f"bodies = {bodies}\n{extra}")


def thrust(name: str, file: str, vehicle: str = "std") -> str:
    return (f'\n[runs.{toml_key(name)}]\nkind = "thrust"\nvehicle = "{vehicle}"\n'
            f'files = ["{file}"]\n')


def toml_key(name: str) -> str:
    """``name`` as a TOML key (quoted unless bare)."""
    if name.replace("_", "").replace("-", "").isalnum() and name.isascii():
        return name
    return '"' + name.replace("\\", "\\\\").replace('"', '\\"') + '"'


CSV_RUN = '\n[runs.{key}.csv]\ntime_column = "time"\n'


def write_good_files(root: Path) -> None:
    """The base campaign's good raw files (bags, QTM, CSV pose, load-cell log, vehicle)."""
    root.mkdir(parents=True, exist_ok=True)
    write_bags(root)
    (root / "ok.tsv").write_text(qtm_text())
    (root / "ok.csv").write_text(pose_csv_text())
    (root / "thrust_ok.csv").write_text(loadcell_text())
    shutil.copy(VEHICLE, root / "std.toml")


VEHICLE = Path(__file__).resolve().parents[2] / "model" / "scenarios" / "vehicles" / "standard.toml"


def damaged(data: bytes, how: str) -> bytes:
    """``data`` emptied, cut to a third, or with its middle overwritten by noise."""
    if how == "empty":
        return b""
    if how == "truncated":
        return data[: len(data) // 3]
    rng = np.random.default_rng(11)
    mid = len(data) // 4
    noise = rng.integers(0, 256, size=len(data) // 2, dtype=np.uint8).tobytes()
    return data[:16] + noise + data[16 + len(noise):] if how == "corrupt-head" else \
        data[:mid] + noise + data[mid + len(noise):]
