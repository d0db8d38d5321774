"""Filter stage speed: a 600 s, 250 Hz, 2-body pose table (14 channels), side by side.

Rows, each the best of several repeats in one run:

- stage: :func:`pipeline.filter.filtering.filter_pose_table` (time cleaning, invalid-sample
  detection incl. frozen repeats, uniform resampling, gaps, sign continuity, Butterworth
  order 6 SOS zero-phase, re-normalisation, Euler recomputed); once with the mocap default
  (no mean filter) and once with the paper's mean filter of 500 samples as well;
- sos all channels: :func:`pipeline.filter.filtering.butter_lowpass` on the 14 channels at once;
- sos per channel: ``scipy.signal.sosfiltfilt`` in a Python loop over the channels;
- tf per channel: ``scipy.signal.filtfilt`` with the (b, a) transfer function (lfilter based),
  looped over the channels — the textbook baseline (and numerically fragile at order 6);
- naive stage: the same job written the usual way, per channel with pandas: interpolate
  every gap (no splitting, no frozen-repeat or zero detection), resample with np.interp,
  ``filtfilt`` (b, a), then re-normalise and recompute Euler angles.

Times are the best wall and CPU time of the repeats (CPU time is steadier when others share
the machine). Ratios are route time / stage time: the filter-only rows show what the stage
adds on top of the bare filter, the naive stage what it saves over the straightforward
implementation.
Target: stage < 0.2 s.
Run: ``.venv/bin/python benchmarks/bench_filter.py``.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pandas as pd
from scipy import signal
from timing import best_times

from pipeline.filter.filtering import FilterParams, butter_lowpass, filter_pose_table

FS = 250.0
DURATION_S = 600.0
CUTOFF_HZ = 5.0
REPEATS = 5
TARGET_S = 0.2


def recording(seed: int = 0) -> pd.DataFrame:
    """Two bodies with noise, a few lost frames and a long gap, like a real capture."""
    rng = np.random.default_rng(seed)
    n = int(DURATION_S * FS)
    t = np.arange(n) / FS + rng.uniform(-2e-5, 2e-5, n)
    cols: dict[str, np.ndarray] = {"t": t}
    for k, name in enumerate(("A", "B")):
        ang = 0.4 * np.sin(2 * np.pi * 0.2 * t + k)
        q = np.stack([np.cos(ang / 2), np.sin(ang / 2), 0 * t, 0 * t], axis=1)
        q += 1e-3 * rng.standard_normal(q.shape)
        q /= np.linalg.norm(q, axis=1, keepdims=True)
        pos = np.column_stack([np.sin(0.1 * t), np.cos(0.1 * t), 0.01 * t + k])
        pos += 1e-4 * rng.standard_normal(pos.shape)
        lost = rng.random(n) < 0.002
        lost[40_000 + 10_000 * k:40_100 + 10_000 * k] = True
        pos[lost] = np.nan
        for i, c in enumerate("xyz"):
            cols[f"{name}.{c}"] = pos[:, i]
        for i, c in enumerate(("qw", "qx", "qy", "qz")):
            cols[f"{name}.{c}"] = q[:, i]
        for c in ("roll", "pitch", "yaw"):
            cols[f"{name}.{c}"] = np.zeros(n)
    table = pd.DataFrame(cols)
    table.attrs["metadata"] = {  # what the bag reader records, for realistic attrs handling
        "source": "recording.bag", "storage": "ros1", "time_source": "header",
        "absolute_start": 1.7e9, "absolute_start_ns": 1_700_000_000_000_000_000,
        "bodies": {b: {"topic": f"/qualisys/{b}/pose", "msgtype": "geometry_msgs/msg/PoseStamped",
                       "frame_ids": ["world"], "decoder": "bulk", "samples": n,
                       "valid": n, "lost": 0, "frozen": 0} for b in ("A", "B")},
        "static_transforms": [{"topic": "/tf_static", "parent": "world", "child": f"cam{i}",
                               "stamp_ns": 0, "translation": [0.0, 0.0, 0.0],
                               "rotation_wxyz": [1.0, 0.0, 0.0, 0.0]} for i in range(6)],
    }
    return table


def naive_stage(table: pd.DataFrame, b: np.ndarray, a: np.ndarray) -> pd.DataFrame:
    """The straightforward per-channel implementation (see the module docstring)."""
    t = table["t"].to_numpy()
    grid = t[0] + np.arange(int((t[-1] - t[0]) * FS) + 1) / FS
    out = {"t": grid}
    for name in ("A", "B"):
        for c in ("x", "y", "z", "qw", "qx", "qy", "qz"):
            s = table[f"{name}.{c}"].interpolate(limit_direction="both")
            out[f"{name}.{c}"] = signal.filtfilt(b, a, np.interp(grid, t, s.to_numpy()))
        q = np.column_stack([out[f"{name}.{c}"] for c in ("qw", "qx", "qy", "qz")])
        q /= np.linalg.norm(q, axis=1, keepdims=True)
        w, x, y, z = q.T
        out[f"{name}.roll"] = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
        out[f"{name}.pitch"] = np.arcsin(np.clip(2 * (w * y - z * x), -1, 1))
        out[f"{name}.yaw"] = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return pd.DataFrame(out)


def best(fn: Callable[[], object]) -> tuple[float, float]:
    """Best wall and CPU time of ``REPEATS`` calls after one warm-up call, s."""
    return best_times(fn, REPEATS, warmup=True)


def main() -> None:
    table = recording()
    channels = [c for c in table.columns if c.split(".")[-1] in
                ("x", "y", "z", "qw", "qx", "qy", "qz")]
    x = table[channels].interpolate(limit_direction="both").to_numpy()
    sos = signal.butter(6, CUTOFF_HZ, fs=FS, output="sos")
    b, a = signal.butter(6, CUTOFF_HZ, fs=FS)
    params = FilterParams("mocap", CUTOFF_HZ)
    with_mean = FilterParams("mocap", CUTOFF_HZ, mean_window=500)
    rows = {
        "stage (filter_pose_table)": best(lambda: filter_pose_table(table, params)),
        "stage + mean filter 500": best(lambda: filter_pose_table(table, with_mean)),
        "sos all channels (butter_lowpass)": best(lambda: butter_lowpass(x, FS, CUTOFF_HZ, 6)),
        "sos per channel (sosfiltfilt loop)": best(
            lambda: [signal.sosfiltfilt(sos, x[:, i]) for i in range(x.shape[1])]),
        "tf per channel (filtfilt b, a loop)": best(
            lambda: [signal.filtfilt(b, a, x[:, i]) for i in range(x.shape[1])]),
        "naive stage (pandas, filtfilt b, a)": best(lambda: naive_stage(table, b, a)),
    }
    stage_w, stage_c = rows["stage (filter_pose_table)"]
    print(f"filter stage: {DURATION_S:g} s at {FS:g} Hz, 2 bodies, {len(channels)} channels, "
          f"{len(table)} rows; best of {REPEATS}")
    print(f"{'route':38s} {'wall s':>8s} {'cpu s':>8s} {'wall ratio':>11s} {'cpu ratio':>10s}")
    for name, (w, c) in rows.items():
        print(f"{name:38s} {w:8.4f} {c:8.4f} {w / stage_w:11.2f} {c / stage_c:10.2f}")
    for name in ("stage (filter_pose_table)", "stage + mean filter 500"):
        w, c = rows[name]
        verdict = "meets" if w < TARGET_S else "MISSES"
        print(f"{name}: wall {w:.3f} s {verdict} the {TARGET_S:g} s target (cpu {c:.3f} s)")


if __name__ == "__main__":
    main()
