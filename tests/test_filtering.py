"""The filter stage: known values, invariants, equivalences, gap handling, bad settings."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy import signal

from pipeline.core.errors import FilterError
from pipeline.core.manifest import FilterSettings
from pipeline.filter.filtering import (
    FilterParams,
    butter_lowpass,
    butterworth_settle_samples,
    clean_time,
    filter_loadcell_table,
    filter_pose_table,
    frozen_repeats,
    guess_stream,
    moving_mean,
    nominal_rate,
    uniform_grid,
)

FS = 250.0


def amplitude(y: np.ndarray, t: np.ndarray, f: float) -> float:
    """Least-squares amplitude of the f-Hz sinusoid in y."""
    a = np.column_stack([np.sin(2 * np.pi * f * t), np.cos(2 * np.pi * f * t)])
    coef, *_ = np.linalg.lstsq(a, y, rcond=None)
    return float(np.hypot(*coef))


def pose_frame(t: np.ndarray, bodies: dict[str, tuple[np.ndarray, np.ndarray]]) -> pd.DataFrame:
    cols: dict[str, np.ndarray] = {"t": t}
    for name, (pos, quat) in bodies.items():
        for i, c in enumerate("xyz"):
            cols[f"{name}.{c}"] = pos[:, i]
        for i, c in enumerate(("qw", "qx", "qy", "qz")):
            cols[f"{name}.{c}"] = quat[:, i]
        for c in ("roll", "pitch", "yaw"):
            cols[f"{name}.{c}"] = np.zeros(len(t))
    return pd.DataFrame(cols)


def roll_quat(angle: np.ndarray) -> np.ndarray:
    z = np.zeros_like(angle)
    return np.stack([np.cos(angle / 2), np.sin(angle / 2), z, z], axis=1)


# --- known values ----------------------------------------------------------------------


@pytest.mark.parametrize("order", [2, 4, 6, 8])
def test_zero_phase_pair_is_minus_6_db_at_cutoff(order):
    t = np.arange(int(40 * FS)) / FS
    fc = 5.0
    y = butter_lowpass(np.sin(2 * np.pi * fc * t), FS, fc, order)
    mid = slice(len(t) // 4, 3 * len(t) // 4)
    gain = amplitude(y[mid], t[mid], fc)
    assert 20 * np.log10(gain) == pytest.approx(-6.0206, abs=0.01)


def test_single_pass_is_minus_3_db_at_cutoff():
    sos = signal.butter(6, 5.0, fs=FS, output="sos")
    t = np.arange(int(40 * FS)) / FS
    y = signal.sosfilt(sos, np.sin(2 * np.pi * 5.0 * t))
    late = slice(len(t) // 2, None)
    assert 20 * np.log10(amplitude(y[late], t[late], 5.0)) == pytest.approx(-3.0103, abs=0.01)


@pytest.mark.parametrize("ratio", [0.1, 0.5, 0.8, 1.5, 2.0, 3.0])
def test_pair_gain_matches_butterworth_magnitude_squared(ratio):
    """The pair's gain is |H|^2 = 1 / (1 + (w/wc)^(2N)), w = tan(pi f / fs) (bilinear design)."""
    fc, n_order = 5.0, 6
    f = ratio * fc
    t = np.arange(int(60 * FS)) / FS
    y = butter_lowpass(np.sin(2 * np.pi * f * t), FS, fc, n_order)
    mid = slice(len(t) // 4, 3 * len(t) // 4)
    warped = np.tan(np.pi * f / FS) / np.tan(np.pi * fc / FS)
    expected = 1.0 / (1.0 + warped ** (2 * n_order))
    assert amplitude(y[mid], t[mid], f) == pytest.approx(expected, rel=2e-3, abs=1e-7)


def test_passband_is_flat():
    fc = 5.0
    t = np.arange(int(60 * FS)) / FS
    mid = slice(len(t) // 4, 3 * len(t) // 4)
    for f in (0.05, 0.2, 0.5, 1.0):
        y = butter_lowpass(np.sin(2 * np.pi * f * t), FS, fc, 6)
        assert abs(amplitude(y[mid], t[mid], f) - 1.0) < 1e-4


def test_moving_mean_known_values():
    x = np.array([1.0, 2.0, 3.0, 4.0, 5.0])
    np.testing.assert_allclose(moving_mean(x, 3), [1.5, 2.0, 3.0, 4.0, 4.5])
    np.testing.assert_allclose(moving_mean(x, 1), x)
    # even window: one more sample after than before
    np.testing.assert_allclose(moving_mean(x, 2), [1.5, 2.5, 3.5, 4.5, 5.0])


def test_nominal_rate_rounds_and_clean_time_counts():
    t = np.array([0.0, 0.004, 0.004, 0.008, 0.006, 0.012, np.nan, 0.016])
    tc = clean_time(t)
    assert (tc.duplicates, tc.out_of_order, tc.nonfinite) == (1, 1, 1)
    np.testing.assert_array_equal(t[tc.keep], [0.0, 0.004, 0.008, 0.012, 0.016])
    assert nominal_rate(t[tc.keep]) == 250.0
    assert nominal_rate(np.arange(10) / 199.7) == pytest.approx(199.7)
    assert len(uniform_grid(0.0, 1.0, 250.0)) == 251


# --- invariants ------------------------------------------------------------------------


def test_symmetric_pulse_stays_symmetric():
    n = 2001
    t = (np.arange(n) - n // 2) / FS
    x = np.exp(-0.5 * (t / 0.05) ** 2)
    y = butter_lowpass(x, FS, 5.0, 6)
    assert np.argmax(y) == n // 2
    np.testing.assert_allclose(y, y[::-1], atol=1e-12)


def test_linear_signal_passes_end_to_end_with_long_padding():
    """Odd extension reproduces a ramp; with padding over the settling length the start-up
    transient is spent in the padding, while scipy's short default padding shows it."""
    t = np.arange(1000) / FS
    x = 3.0 * t - 2.0
    settle = butterworth_settle_samples(FS, 5.0, 6)
    np.testing.assert_allclose(butter_lowpass(x, FS, 5.0, 6, padlen=3 * settle), x, atol=1e-5)
    assert np.abs(butter_lowpass(x, FS, 5.0, 6) - x).max() > 1e-3


def test_edge_settling_reach():
    """Beyond settle samples from an edge, the output equals that of a longer record."""
    rng = np.random.default_rng(3)
    x = rng.standard_normal(6000)
    settle = butterworth_settle_samples(FS, 5.0, 6)
    inner = slice(2000, 4000)
    y_long = butter_lowpass(x, FS, 5.0, 6)[inner]
    y_short = butter_lowpass(x[inner], FS, 5.0, 6)
    diff = np.abs(y_short - y_long)
    scale = np.std(y_long)
    assert diff[settle:-settle].max() < 0.02 * scale
    assert diff[:5].max() > 0.02 * scale  # the edge transient is real, not hidden
    assert 50 < settle < 300


def test_quaternions_unit_and_sign_continuous_after_filtering():
    rng = np.random.default_rng(1)
    n = 3000
    t = np.arange(n) / FS
    angle = 2.5 * np.sin(2 * np.pi * 0.3 * t)  # sweeps through +-143 deg
    q = roll_quat(angle) + 0.002 * rng.standard_normal((n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    flips = rng.random(n) < 0.3
    q[flips] *= -1.0  # hemisphere flips, as a driver might publish them
    pos = np.column_stack([np.sin(t), np.cos(t), t])
    out = filter_pose_table(pose_frame(t, {"A": (pos, q)}), FilterParams("mocap", 5.0))
    qo = out[["A.qw", "A.qx", "A.qy", "A.qz"]].to_numpy()
    np.testing.assert_allclose(np.linalg.norm(qo, axis=1), 1.0, atol=1e-12)
    assert np.all(np.einsum("ij,ij->i", qo[1:], qo[:-1]) > 0)
    roll = out["A.roll"].to_numpy()
    mid = slice(200, -200)
    np.testing.assert_allclose(np.unwrap(roll[mid]), angle[mid], atol=0.01)


# --- equivalences ----------------------------------------------------------------------


def test_sos_matches_transfer_function_route_where_stable():
    rng = np.random.default_rng(2)
    x = rng.standard_normal(4000)
    b, a = signal.butter(4, 20.0, fs=FS)
    y_tf = signal.filtfilt(b, a, x, padlen=15)
    y_sos = butter_lowpass(x, FS, 20.0, 4)
    np.testing.assert_allclose(y_sos, y_tf, atol=1e-9)


def test_tf_route_breaks_at_order_6_low_cutoff_while_sos_holds():
    """Why second-order sections: the (b, a) form loses the passband at low cutoffs."""
    fs, fc = 1000.0, 0.5
    t = np.arange(int(200 * fs)) / fs
    x = np.sin(2 * np.pi * 0.05 * t)
    b, a = signal.butter(6, fc, fs=fs)
    mid = slice(len(t) // 4, 3 * len(t) // 4)
    y_sos = butter_lowpass(x, fs, fc, 6)
    assert abs(amplitude(y_sos[mid], t[mid], 0.05) - 1.0) < 1e-3
    with np.errstate(all="ignore"):
        y_tf = signal.filtfilt(b, a, x)
    bad = not np.all(np.isfinite(y_tf)) or abs(amplitude(y_tf[mid], t[mid], 0.05) - 1) > 0.01
    assert bad


def test_stage_equals_primitives_on_clean_uniform_input():
    rng = np.random.default_rng(4)
    n = 2000
    t = np.arange(n) / FS
    pos = rng.standard_normal((n, 3)).cumsum(axis=0) * 1e-3
    q = roll_quat(0.1 * np.sin(t))
    out = filter_pose_table(pose_frame(t, {"A": (pos, q)}), FilterParams("mocap", 5.0))
    np.testing.assert_allclose(out["t"], t, atol=1e-12)
    pad = 3 * butterworth_settle_samples(FS, 5.0, 6)
    np.testing.assert_allclose(out["A.y"], butter_lowpass(pos[:, 1], FS, 5.0, 6, padlen=pad),
                               atol=1e-12)


# --- gaps, segments, invalid samples ---------------------------------------------------


def ramp_table(n: int = 2500) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    t = np.arange(n) / FS
    pos = np.column_stack([0.5 * t, -t, 2.0 + 0 * t])
    return t, pos, roll_quat(0.2 * t)


def test_short_gap_is_interpolated_and_reported():
    t, pos, q = ramp_table()
    pos[1000:1025] = np.nan  # 0.1 s lost
    out = filter_pose_table(pose_frame(t, {"A": (pos, q)}), FilterParams("mocap", 5.0))
    rep = out.attrs["metadata"]["filter"]["groups"]["A"]
    assert rep["segments"] == 1 and rep["long_gaps"] == 0
    assert rep["interpolated_gaps"] == 1
    assert rep["interpolated_total_s"] == pytest.approx(25 / FS, abs=1e-9)
    assert out["A.x"].notna().all()
    np.testing.assert_allclose(out["A.x"].iloc[1000:1025], 0.5 * t[1000:1025], atol=1e-6)


def test_long_gap_splits_and_is_reported():
    t, pos, q = ramp_table()
    pos[1000:1100] = np.nan  # 0.4 s lost > max_gap_s 0.2
    out = filter_pose_table(pose_frame(t, {"A": (pos, q)}), FilterParams("mocap", 5.0))
    rep = out.attrs["metadata"]["filter"]["groups"]["A"]
    assert rep["segments"] == 2 and rep["long_gaps"] == 1
    gap = rep["long_gap_list"][0]
    assert gap["start"] == pytest.approx(t[999]) and gap["end"] == pytest.approx(t[1100])
    assert gap["missing_s"] == pytest.approx(100 / FS)
    assert out["A.x"].iloc[1000:1100].isna().all()
    assert out["A.x"].iloc[:1000].notna().all() and out["A.x"].iloc[1100:].notna().all()
    seg = rep["segment_list"]
    assert seg[0]["end"] == pytest.approx(t[999]) and seg[1]["start"] == pytest.approx(t[1100])
    settle = out.attrs["metadata"]["filter"]["edge"]["settle_samples"]
    assert seg[1]["settled_start"] == pytest.approx(t[1100 + settle])


def test_zeros_and_frozen_repeats_are_gaps():
    rng = np.random.default_rng(5)
    t, pos, q = ramp_table()
    pos += 1e-4 * rng.standard_normal(pos.shape)
    pos[500:510] = 0.0
    q[500:510] = 0.0
    pos[1500:1520] = pos[1499]
    q[1500:1520] = q[1499]
    out = filter_pose_table(pose_frame(t, {"A": (pos, q)}), FilterParams("mocap", 5.0))
    rep = out.attrs["metadata"]["filter"]["groups"]["A"]
    assert rep["invalid_by_cause"] == {"nan": 0, "zeros": 10, "held": 20}
    assert rep["interpolated_gaps"] == 2
    off = filter_pose_table(pose_frame(t, {"A": (pos, q)}),
                            FilterParams("mocap", 5.0, frozen_min_repeats=0))
    assert off.attrs["metadata"]["filter"]["groups"]["A"]["invalid_by_cause"]["held"] == 0


def test_duplicates_and_out_of_order_are_dropped_and_counted():
    t, pos, q = ramp_table(1000)
    df = pose_frame(t, {"A": (pos, q)})
    df = pd.concat([df, df.iloc[[10, 20]], df.iloc[[5]]]).reset_index(drop=True)
    df = pd.concat([df.iloc[:30], df.iloc[1000:], df.iloc[30:1000]]).reset_index(drop=True)
    out = filter_pose_table(df, FilterParams("mocap", 5.0))
    rep = out.attrs["metadata"]["filter"]
    assert rep["dropped_duplicates"] + rep["dropped_out_of_order"] == 3
    assert rep["dropped_out_of_order"] >= 1
    assert len(out) == 1000
    np.testing.assert_allclose(out["A.x"], 0.5 * t, atol=1e-7)


def test_jittered_stamps_resample_to_nominal_rate():
    rng = np.random.default_rng(6)
    n = 2500
    t = np.arange(n) / FS + rng.uniform(-4e-4, 4e-4, n)
    pos = np.column_stack([1.0 + 0.3 * t, 0 * t, 0 * t])
    out = filter_pose_table(pose_frame(t, {"A": (pos, roll_quat(0 * t))}),
                            FilterParams("mocap", 5.0))
    assert out.attrs["metadata"]["filter"]["fs_hz"] == 250.0
    np.testing.assert_allclose(np.diff(out["t"]), 1 / FS, atol=1e-12)
    np.testing.assert_allclose(out["A.x"], 1.0 + 0.3 * out["t"], atol=1e-7)


def test_interleaved_bodies_keep_their_rate():
    """Bodies stamped half a period apart (rows alternate) do not double the rate."""
    n = 1500
    ta = np.arange(n) / FS
    tb = ta + 0.5 / FS
    t = np.sort(np.concatenate([ta, tb]))
    pos_a = np.full((2 * n, 3), np.nan)
    pos_b = np.full((2 * n, 3), np.nan)
    pos_a[0::2] = np.column_stack([ta, ta, ta]) + 1.0
    pos_b[1::2] = np.column_stack([tb, tb, tb]) + 1.0
    qa, qb = roll_quat(0 * t), roll_quat(0 * t)
    out = filter_pose_table(pose_frame(t, {"A": (pos_a, qa), "B": (pos_b, qb)}),
                            FilterParams("mocap", 5.0))
    assert out.attrs["metadata"]["filter"]["fs_hz"] == 250.0
    assert out["A.x"].notna().all()
    np.testing.assert_allclose(out["B.x"].iloc[1:], out["t"].iloc[1:] + 1.0, atol=1e-7)


def test_edge_trim_removes_settling_samples():
    t, pos, q = ramp_table()
    p = FilterParams("mocap", 5.0, edge="trim")
    out = filter_pose_table(pose_frame(t, {"A": (pos, q)}), p)
    settle = out.attrs["metadata"]["filter"]["edge"]["settle_samples"]
    assert len(out) == len(t) - 2 * settle
    assert out["t"].iloc[0] == pytest.approx(t[settle])


def test_short_segment_is_dropped_and_reported():
    t, pos, q = ramp_table()
    pos[1000:1200] = np.nan
    pos[1210:1400] = np.nan  # leaves a 10-sample island
    out = filter_pose_table(pose_frame(t, {"A": (pos, q)}), FilterParams("mocap", 5.0))
    rep = out.attrs["metadata"]["filter"]["groups"]["A"]
    assert rep["segments"] == 2 and rep["dropped_segment_count"] == 1
    assert rep["dropped_segments"][0]["samples"] == 10
    assert out["A.x"].iloc[1200:1210].isna().all()


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(gaps=st.lists(st.tuples(st.integers(100, 2700), st.integers(1, 120)), max_size=4),
       max_gap=st.sampled_from([0.05, 0.2, 0.5]))
def test_random_gaps_keep_invariants(gaps, max_gap):
    n = 3000
    t = np.arange(n) / FS
    pos = np.column_stack([np.sin(t), 0.1 * t, np.cos(t)])
    q = roll_quat(0.5 * np.sin(t))
    lost = np.zeros(n, dtype=bool)
    for start, length in gaps:
        lost[start:start + length] = True
    pos[lost] = np.nan
    out = filter_pose_table(pose_frame(t, {"A": (pos, q)}),
                            FilterParams("mocap", 5.0, max_gap_s=max_gap))
    rep = out.attrs["metadata"]["filter"]["groups"]["A"]
    assert len(out) == n
    assert rep["segments"] + rep["dropped_segment_count"] == rep["long_gaps"] + 1
    assert rep["invalid_samples"] == int(lost.sum())
    qo = out[["A.qw", "A.qx", "A.qy", "A.qz"]].to_numpy()
    ok = np.isfinite(qo).all(axis=1)
    np.testing.assert_allclose(np.linalg.norm(qo[ok], axis=1), 1.0, atol=1e-12)
    # every NaN output row lies in a long gap or a dropped segment, never in a short gap
    finite = out["A.x"].notna().to_numpy()
    for g in rep["long_gap_list"]:
        inside = (out["t"] > g["start"] + 1e-9) & (out["t"] < g["end"] - 1e-9)
        assert not finite[inside.to_numpy()].any()
    assert finite.sum() >= n - lost.sum() - sum(d["samples"] for d in rep["dropped_segments"]) \
        - sum(round(g["missing_s"] * FS) for g in rep["long_gap_list"])


# --- load cells ------------------------------------------------------------------------


def test_loadcell_filtering_holds_pwm_and_sums_cells():
    rng = np.random.default_rng(7)
    fs = 200.0
    n = 8000
    t = np.arange(n) / fs
    pwm = np.where(t < 20, 1500.0, 1560.0)
    true = np.where(t < 20, 0.0, 1.2)
    df = pd.DataFrame({"t": t, "pwm": pwm})
    for k in range(3):
        df[f"cell_{k + 1}"] = true / 3 + 0.05 * rng.standard_normal(n)
    df["thrust"] = df[["cell_1", "cell_2", "cell_3"]].sum(axis=1)
    p = FilterParams.from_settings(FilterSettings(), "loadcell")
    assert (p.cutoff_hz, p.mean_window_s) == (2.0, 2.5)  # the paper's 500 samples at 200 Hz
    out = filter_loadcell_table(df, p)
    assert list(out.columns) == ["t", "pwm", "cell_1", "cell_2", "cell_3", "thrust"]
    np.testing.assert_array_equal(out["pwm"], pwm)
    np.testing.assert_allclose(out["thrust"], out[["cell_1", "cell_2", "cell_3"]].sum(axis=1),
                               atol=1e-12)
    plateau = out.loc[(out.t > 25) & (out.t < 38), "thrust"]
    assert plateau.mean() == pytest.approx(1.2, abs=0.01)
    assert plateau.std() < 0.01 < df.loc[(df.t > 25) & (df.t < 38), "thrust"].std()
    assert out.attrs["metadata"]["filter"]["edge"]["settle_samples"] > 249
    assert out.attrs["metadata"]["filter"]["parameters"]["mean_window"] == 500
    assert guess_stream(df) == "loadcell" and guess_stream(out) == "loadcell"


# --- bad settings and tables -----------------------------------------------------------


def test_cutoff_above_nyquist_names_the_numbers():
    t, pos, q = ramp_table(500)
    with pytest.raises(FilterError) as info:
        filter_pose_table(pose_frame(t, {"A": (pos, q)}),
                          FilterParams("mocap", 200.0, cutoff_origin="run"))
    assert (info.value.path, info.value.key) == (None, "cutoff_hz")
    assert info.value.message == ("above the Nyquist frequency (125 Hz) of the 250 Hz stream; "
                                  "choose less than 125")


@pytest.mark.parametrize("kwargs, message", [
    ({"stream": "imu"}, "must be one of mocap, loadcell"),
    ({"order": 0}, "must be between 1 and 12"),
    ({"cutoff_hz": -1.0}, "must be positive"),
    ({"mean_window": 0}, "must be at least 1"),
    ({"edge": "hide"}, "must be one of report, trim"),
    ({"resample_hz": 0.0}, "must be positive"),
    ({"max_gap_s": 0.0}, "must be positive"),
    ({"frozen_min_repeats": -1}, "must be >= 0"),
])
def test_bad_parameters(kwargs, message):
    base = {"stream": "mocap", "cutoff_hz": 5.0, **kwargs}
    with pytest.raises(FilterError, match=message) as info:
        FilterParams(**base)
    assert info.value.path is None and info.value.key == next(iter(kwargs))


@pytest.mark.parametrize("name, value", [
    ("mocap_cutoff_hz", 0.0), ("loadcell_cutoff_hz", -2.0), ("order", 13),
    ("mean_window_s", 0.0), ("mean_window_s", -2.5), ("mocap_mean_window", 0), ("max_gap_s", 0.0), ("resample_hz", -1.0)])
def test_manifest_and_stage_refuse_the_same_values(name, value):
    """One set of rules: a value FilterSettings refuses, FilterParams refuses (same words)."""
    from pipeline.core.errors import ManifestError
    from pipeline.core.manifest import FilterSettings
    from pipeline.filter.filtering import setting_names

    with pytest.raises(ManifestError) as manifest:
        FilterSettings(**{name: value})
    stream = "loadcell" if name in ("loadcell_cutoff_hz", "mean_window_s") else "mocap"
    field = next(k for k, v in setting_names(stream).items() if v == name)
    with pytest.raises(FilterError) as stage:
        FilterParams.from_settings(FilterSettings(), stream, **{field: value})
    assert (manifest.value.key, stage.value.key) == (name, field)
    assert manifest.value.message == stage.value.message


def test_all_nan_body_is_an_error():
    t, pos, q = ramp_table(500)
    pos[:] = np.nan
    with pytest.raises(FilterError, match=r"<input>: body A has no valid samples"):
        filter_pose_table(pose_frame(t, {"A": (pos, q)}), FilterParams("mocap", 5.0))


def test_all_nan_cell_is_an_error():
    df = pd.DataFrame({"t": np.arange(100) / 200.0, "pwm": 1500.0, "cell_1": 1.0,
                       "cell_2": np.nan, "thrust": 1.0})
    with pytest.raises(FilterError, match="channel\\(s\\) cell_2 have no finite samples"):
        filter_loadcell_table(df, FilterParams("loadcell", 2.0))


def test_table_without_bodies_or_time():
    with pytest.raises(FilterError, match="no bodies"):
        filter_pose_table(pd.DataFrame({"t": [0.0, 1.0]}), FilterParams("mocap", 5.0))
    with pytest.raises(FilterError, match="no 't' column"):
        filter_pose_table(pose_frame(np.arange(3.0), {"A": (np.ones((3, 3)), np.ones((3, 4)))})
                          .drop(columns="t"), FilterParams("mocap", 5.0))


# --- channels-first twins of the ingest helpers ----------------------------------------


@settings(max_examples=30, deadline=None)
@given(runs=st.lists(st.tuples(st.integers(0, 390), st.integers(1, 8)), max_size=6),
       min_repeats=st.integers(1, 5), seed=st.integers(0, 2**16))
def test_frozen_repeats_equals_ingest_detection(runs, min_repeats, seed):
    from pipeline.core.posetable import detect_frozen_repeats

    rng = np.random.default_rng(seed)
    x = rng.standard_normal((7, 400))
    for start, length in runs:
        x[:, start:start + length] = x[:, [start - 1 if start else 0]]
    ours = frozen_repeats(x, min_repeats)
    theirs = detect_frozen_repeats(x[:3].T, x[3:].T, min_repeats=min_repeats)
    np.testing.assert_array_equal(ours, theirs)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**16), flip_rate=st.floats(0.0, 0.9))
def test_sign_continuity_in_place_on_channels_first_rows(seed, flip_rate):
    """The stage's use of the one helper: in place on the (4, n) rows of its channel block."""
    from model.rotation import continuous_sign

    rng = np.random.default_rng(seed)
    q = roll_quat(np.cumsum(0.05 * rng.standard_normal(300)))
    q[rng.random(300) < flip_rate] *= -1
    block = np.vstack([np.zeros((3, 300)), q.T])
    continuous_sign(block[3:7].T, inplace=True)
    np.testing.assert_array_equal(block[3:7].T, continuous_sign(q))
    assert (np.einsum("ij,ij->i", block[3:7].T[1:], block[3:7].T[:-1]) >= 0).all()


def test_downsampling_filters_first_so_nothing_aliases():
    """102 Hz sampled at 50 Hz would alias to 2 Hz, inside the 5 Hz passband."""
    n = int(20 * FS)
    t = np.arange(n) / FS
    x = 1.0 + 0.2 * np.sin(2 * np.pi * 0.5 * t) + 0.5 * np.sin(2 * np.pi * 102.0 * t)
    pos = np.column_stack([x, 0 * t + 1.0, 0 * t + 1.0])
    out = filter_pose_table(pose_frame(t, {"A": (pos, roll_quat(0 * t))}),
                            FilterParams("mocap", 5.0, resample_hz=50.0))
    rep = out.attrs["metadata"]["filter"]
    assert (rep["fs_hz"], rep["filter_fs_hz"]) == (50.0, 250.0)
    np.testing.assert_allclose(np.diff(out["t"]), 0.02, atol=1e-12)
    mid = slice(100, -100)
    to, xo = out["t"].to_numpy()[mid], out["A.x"].to_numpy()[mid]
    assert amplitude(xo - 1.0, to, 2.0) < 1e-3
    assert amplitude(xo - 1.0, to, 0.5) == pytest.approx(0.2, rel=1e-3)
    with pytest.raises(FilterError, match=r"the 8 Hz output rate has a Nyquist frequency "
                                          r"\(4 Hz\) below the cutoff \(5 Hz\); choose more "
                                          r"than 10"):
        filter_pose_table(pose_frame(t, {"A": (pos, roll_quat(0 * t))}),
                          FilterParams("mocap", 5.0, resample_hz=8.0))


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**16), n=st.integers(2, 400), fs=st.floats(1.0, 60.0))
def test_resampling_equals_numpy_interp(seed, n, fs):
    """The counting search of the stage's resampler against np.interp, channel by channel."""
    from pipeline.filter.filtering import _resample

    rng = np.random.default_rng(seed)
    ts = np.sort(rng.uniform(0.0, 10.0, n))
    ts[0] = 0.0
    tg = uniform_grid(0.0, float(ts[-1]), fs)
    xs = rng.standard_normal((3, n))
    expected = np.stack([np.interp(tg, ts, xs[c]) for c in range(3)])
    np.testing.assert_allclose(_resample(tg, ts, xs), expected, atol=1e-9)


@settings(max_examples=60, deadline=None)
@given(n=st.integers(1, 60), window=st.integers(1, 80), seed=st.integers(0, 2**16),
       axis=st.sampled_from([0, 1]))
def test_moving_mean_equals_its_definition(n, window, seed, axis):
    """Centred window [k - (w-1)//2, k + w//2], cut at the ends: against a direct loop."""
    rng = np.random.default_rng(seed)
    x = rng.standard_normal((n, 3)) if axis == 0 else rng.standard_normal((3, n))
    a = np.moveaxis(x, axis, 0)
    lo_half, hi_half = (window - 1) // 2, window // 2
    expected = np.stack([a[max(0, k - lo_half):min(n, k + hi_half + 1)].mean(axis=0)
                         for k in range(n)])
    np.testing.assert_allclose(np.moveaxis(moving_mean(x, window, axis=axis), axis, 0),
                               expected, atol=1e-12)


def test_bodies_filtered_side_by_side_equal_one_thread(monkeypatch):
    """Threads change nothing: the same table, report and errors on 1 and 3 threads."""
    from pipeline.core import threads

    rng = np.random.default_rng(5)
    n = 3000
    t = np.arange(n) / FS + rng.uniform(-1e-5, 1e-5, n)
    bodies = {}
    for k in range(4):
        pos = np.column_stack([np.sin(0.3 * t + k), np.cos(0.2 * t), 0.01 * t + k])
        pos[rng.random(n) < 0.01] = np.nan
        pos[1000 + 300 * k:1100 + 300 * k] = np.nan  # a long gap per body, at its own time
        bodies[f"B{k}"] = (pos, roll_quat(0.3 * np.sin(t + k)))
    table = pose_frame(t, bodies)
    runs = {}
    for cpus in (1, 3):
        monkeypatch.setattr(threads, "usable_cpus", lambda c=cpus: c)
        runs[cpus] = filter_pose_table(table, FilterParams("mocap", 5.0, mean_window=50))
    pd.testing.assert_frame_equal(runs[1], runs[3])
    assert runs[1].attrs == runs[3].attrs
    assert runs[1].attrs["metadata"]["filter"]["groups"]["B2"]["long_gaps"] == 1
    bad = table.copy()
    bad[["B2.x", "B2.y", "B2.z"]] = np.nan  # the third body's error, whichever thread meets it
    with pytest.raises(FilterError, match=r"body B2 has no valid samples"):
        filter_pose_table(bad, FilterParams("mocap", 5.0))
