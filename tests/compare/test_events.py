"""Release and onset detection, and the check of manifest values."""

from __future__ import annotations

import re

import numpy as np
import pandas as pd
import pytest

from model.rotation import quat_from_rpy
from pipeline.core.errors import CompareError
from pipeline.core.posetable import pose_frame
from pipeline.runsim.events import EventSettings, detect_pwm_onset, find_event, static_window

RATE = 250.0


def _release(t0: float, alpha: float = 0.4, n: float = 10.0, sigma: float = 0.0,
             seed: int = 0) -> pd.DataFrame:
    """Two bodies held still, then rolling with angular acceleration alpha from t0."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(n * RATE)) / RATE
    h = np.maximum(t - t0, 0.0)
    roll = 0.3 + 0.5 * alpha * h**2 + rng.normal(0, sigma, len(t))
    poses = {}
    for body, dy in (("A", 0.0), ("B", 0.596)):
        q = np.array([quat_from_rpy(r, 0.0, 0.2) for r in roll])
        p = np.column_stack([np.zeros(len(t)), dy * np.cos(roll), dy * np.sin(roll)])
        poses[body] = (p + rng.normal(0, sigma, p.shape), q)
    return pose_frame(t, poses)


@pytest.mark.parametrize("t0", [2.0, 3.137])
def test_release_found_on_a_clean_ramp(t0):
    ev = find_event(_release(t0), ["A", "B"], "release", None)
    assert ev.event == "release" and not ev.from_manifest
    assert ev.t_event == pytest.approx(t0, abs=0.01)
    assert ev.signal == "angular_rate"
    assert "detected" in ev.method


def test_release_found_in_noise():
    # 1 mrad / 1 mm white noise at 250 Hz: the hinge fit keeps the start within 40 ms
    ev = find_event(_release(2.5, sigma=1e-3, seed=4), ["A", "B"], "release", None)
    assert ev.t_event == pytest.approx(2.5, abs=0.04)


def test_no_motion_is_an_error():
    t = np.arange(2500) / RATE
    q = np.tile(quat_from_rpy(0.1, 0.0, 0.0), (len(t), 1))
    still = pose_frame(t, {"A": (np.zeros((len(t), 3)), q)})
    with pytest.raises(CompareError, match="no motion found"):
        find_event(still, ["A"], "release", None)


def test_a_manifest_release_time_overrides_and_agrees():
    ev = find_event(_release(2.0), ["A", "B"], "release", 2.05)
    assert ev.from_manifest and ev.t_event == 2.05
    assert ev.detected == pytest.approx(2.0, abs=0.01)
    assert ev.warnings == ()
    assert ev.method.startswith("manifest release_time_s")


def test_a_manifest_release_time_long_after_the_motion_is_reported():
    ev = find_event(_release(2.0), ["A", "B"], "release", 6.0)
    assert ev.t_event == 6.0
    assert len(ev.warnings) == 1
    found = re.search(r"strong motion already from ([0-9.]+) s", ev.warnings[0])
    assert found and float(found.group(1)) == pytest.approx(2.0, abs=0.01)


def test_a_manifest_release_time_where_nothing_happens_is_reported():
    ev = find_event(_release(5.0), ["A", "B"], "release", 1.5)
    assert len(ev.warnings) == 1
    found = re.search(r"nothing happens at it, the motion starts at ([0-9.]+) s", ev.warnings[0])
    assert found and float(found.group(1)) == pytest.approx(5.0, abs=0.01)


def test_a_manifest_time_outside_the_record_is_an_error():
    with pytest.raises(CompareError, match="outside the record"):
        find_event(_release(2.0), ["A", "B"], "release", 99.0)


def test_onset_from_the_pwm_table():
    table = _release(3.0)
    t = 0.007 + np.arange(500) / 50.0
    pwm = pd.DataFrame({"t": t, "A.T1": np.where(t >= 2.9, 1600.0, 1500.0)})
    ev = find_event(table, ["A", "B"], "onset", None,
                    pwm_onset=detect_pwm_onset(pwm, EventSettings()))
    assert ev.signal == "pwm"
    assert ev.t_event == pytest.approx(t[t >= 2.9][0])
    assert "(100 us)" in ev.method


def test_onset_without_pwm_is_the_motion_onset():
    ev = find_event(_release(3.0), ["A", "B"], "onset", None)
    assert ev.signal == "linear_speed"
    assert ev.t_event == pytest.approx(3.0, abs=0.03)


def test_static_window():
    assert static_window(0.0, 3.0) == (0.0, 2.85)
    assert static_window(0.0, 10.0, max_s=5.0) == (5.0, 9.85)
    assert static_window(0.0, 0.2) is None


def test_settings_are_checked():
    with pytest.raises(CompareError, match="k_sigma must be positive"):
        EventSettings(k_sigma=0.0)
