"""Data-quality measures against streams whose rate, jitter, losses and noise are known."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from model.rotation import quat_from_rpy, rpy_from_quat
from pipeline.core.timeline import runs_of
from pipeline.filter.filtering import FilterParams, filter_pose_table
from pipeline.quality.document import run_quality
from pipeline.quality.measures import _wrapped_range_deg, spacing_stats
from pipeline.report.figures import readable_angles_deg


def _table(t: np.ndarray, pos: np.ndarray, rpy: np.ndarray, body: str = "A") -> pd.DataFrame:
    q = quat_from_rpy(rpy[:, 0], rpy[:, 1], rpy[:, 2])
    cols = {"t": t}
    for i, a in enumerate("xyz"):
        cols[f"{body}.{a}"] = pos[:, i]
    for i, a in enumerate(("qw", "qx", "qy", "qz")):
        cols[f"{body}.{a}"] = q[:, i]
    e = rpy_from_quat(q)
    for i, a in enumerate(("roll", "pitch", "yaw")):
        cols[f"{body}.{a}"] = e[:, i]
    return pd.DataFrame(cols)


def _still_with_noise(sigma_m: float, sigma_rad: float, fs: float = 250.0, seconds: float = 30,
                      seed: int = 0) -> pd.DataFrame:
    rng = np.random.default_rng(seed)
    t = np.arange(0, seconds, 1 / fs)
    pos = np.array([0.3, -0.2, 1.0]) + rng.normal(0, sigma_m, (t.size, 3))
    rpy = rng.normal(0, sigma_rad, (t.size, 3))
    # the run moves after 20 s: the stillest window must be found before
    late = t > 20
    pos[late, 0] += 0.2 * np.sin(2 * (t[late] - 20))
    return _table(t, pos, rpy)


def test_noise_floor_recovers_the_white_noise_level():
    sigma_m, sigma_rad = 0.5e-3, np.radians(0.1)
    raw = _still_with_noise(sigma_m, sigma_rad)
    filt = filter_pose_table(raw, FilterParams("mocap", cutoff_hz=5.0))
    q = run_quality(raw, filt, ["A"], "r")["bodies"]["A"]
    noise = q["noise"]
    assert noise["end_s"] <= 20.5
    # white noise through a 5 Hz low-pass at 250 Hz keeps 5/125 of its variance
    expected_mm = sigma_m * 1e3 * np.sqrt(1 - 5 / 125)
    assert noise["position_rms_mm"] == pytest.approx(expected_mm, rel=0.12)
    # small-angle: the rotation angle of three independent N(0, s) angles has RMS s*sqrt(3)
    expected_deg = np.degrees(sigma_rad) * np.sqrt(3) * np.sqrt(1 - 5 / 125)
    assert noise["attitude_rms_deg"] == pytest.approx(expected_deg, rel=0.12)
    assert noise["motion_mm"] < 10 * sigma_m * 1e3


def test_rate_jitter_and_lost_intervals():
    rng = np.random.default_rng(1)
    fs, jitter_s = 100.0, 0.0004
    t = np.arange(0, 60, 1 / fs) + rng.normal(0, jitter_s, 6000)
    t.sort()
    pos = rng.normal(0, 1e-4, (t.size, 3)) + np.array([0.1, 0.2, 0.3])  # no exact repeats
    raw = _table(t, pos, np.zeros((t.size, 3)))
    lost = [(1000, 1010), (3000, 3050), (5000, 5003)]
    for a, b in lost:
        raw.loc[a:b - 1, [c for c in raw.columns if c != "t"]] = np.nan
    rate, std_ms, p99_ms = spacing_stats(t[np.isfinite(raw["A.x"].to_numpy())])
    assert rate == pytest.approx(fs, rel=2e-3)
    # spacings are differences of two jittered stamps: std sqrt(2) * jitter
    assert std_ms == pytest.approx(np.sqrt(2) * jitter_s * 1e3, rel=0.1)
    assert p99_ms > std_ms
    filt = filter_pose_table(raw, FilterParams("mocap", cutoff_hz=5.0, max_gap_s=0.2))
    q = run_quality(raw, filt, ["A"], "r")["bodies"]["A"]
    assert q["lost"] == sum(b - a for a, b in lost)
    assert q["lost_interval_count"] == 3
    assert [iv["samples"] for iv in q["lost_intervals"]] == [10, 50, 3]
    # without the reader's counts a NaN row is a gap in the body's valid stamps: the time of
    # a missing sample is spread evenly over the gap, within the stamps' jitter of t[3000]
    assert q["lost_intervals"][1]["start_s"] == pytest.approx(t[3000], abs=5 * jitter_s)
    # 0.1 s and 0.03 s are bridged, 0.5 s is split (max_gap_s = 0.2)
    assert q["interpolated_gaps"] == 2 and q["split_gaps"] == 1


@given(st.lists(st.booleans(), max_size=60))
def test_runs_of_matches_a_plain_scan(mask):
    runs, start = [], None
    for i, m in enumerate([*mask, False]):
        if m and start is None:
            start = i
        if not m and start is not None:
            runs.append((start, i))
            start = None
    assert runs_of(np.array(mask, dtype=bool)) == runs


@settings(max_examples=50)
@given(st.floats(-170, 170), st.floats(0, 300))
def test_wrapped_range_is_the_arc_covered(center, width):
    a = np.radians(np.linspace(center - width / 2, center + width / 2, 400))
    assert _wrapped_range_deg(a) == pytest.approx(width, abs=1.0)


def test_a_spinning_body_is_drawn_wrapped_and_a_rocking_one_unwrapped():
    t = np.linspace(0, 100, 5000)
    spin = np.angle(np.exp(1j * 2 * np.pi * 0.5 * t))  # 50 turns, as the model wraps it
    s, _ = readable_angles_deg(spin, spin)
    assert np.nanmax(s) <= 180 and np.nanmin(s) >= -180 and np.isnan(s).sum() > 40
    rock = np.angle(np.exp(1j * (np.pi - 0.3 + 0.5 * np.sin(t))))  # crosses +-180
    s, _ = readable_angles_deg(rock, rock)
    assert not np.isnan(s).any() and np.nanmax(s) - np.nanmin(s) < 60  # one piece
