"""Pose-table assembly: Euler angles, sign continuity, frozen repeats, joins and counts."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from model.rotation import continuous_sign, rpy_from_quat
from pipeline.core.posetable import BODY_COLUMNS, detect_frozen_repeats
from pipeline.ingest.pose import (
    BodyTrack,
    drop_unordered,
    pose_table,
    track_from_stamps,
)


def quat_from_euler(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """q = q_z(yaw) q_y(pitch) q_x(roll), [w, x, y, z] (Fossen 2011, eq. 2.83)."""
    cr, sr = np.cos(roll / 2), np.sin(roll / 2)
    cp, sp = np.cos(pitch / 2), np.sin(pitch / 2)
    cy, sy = np.cos(yaw / 2), np.sin(yaw / 2)
    return np.array([
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    ])  # fmt: skip


def test_euler_known_values() -> None:
    s = np.sqrt(0.5)
    q = np.array([
        [1.0, 0.0, 0.0, 0.0],  # identity
        [s, s, 0.0, 0.0],  # +90 deg about x
        [s, 0.0, s, 0.0],  # +90 deg about y (gimbal limit)
        [s, 0.0, 0.0, s],  # +90 deg about z
        [0.0, 0.0, 0.0, 1.0],  # 180 deg about z
        [np.nan] * 4,
    ])  # fmt: skip
    e = rpy_from_quat(q, unit=True)
    np.testing.assert_array_equal(e, rpy_from_quat(q), strict=True)  # unit already
    np.testing.assert_allclose(e[0], [0, 0, 0], atol=1e-15)
    np.testing.assert_allclose(e[1], [np.pi / 2, 0, 0], atol=1e-15)
    np.testing.assert_allclose(e[2, 1], np.pi / 2, atol=1e-7)
    np.testing.assert_allclose(e[3], [0, 0, np.pi / 2], atol=1e-15)
    np.testing.assert_allclose(abs(e[4, 2]), np.pi, atol=1e-15)
    assert np.isnan(e[5]).all()


@settings(max_examples=200, deadline=None)
@given(
    roll=st.floats(-3.1, 3.1),
    pitch=st.floats(-1.5, 1.5),
    yaw=st.floats(-3.1, 3.1),
    sign=st.sampled_from([1.0, -1.0]),
)
def test_euler_round_trip(roll: float, pitch: float, yaw: float, sign: float) -> None:
    q = sign * quat_from_euler(roll, pitch, yaw)  # -q is the same rotation
    np.testing.assert_allclose(rpy_from_quat(q[None], unit=True)[0], [roll, pitch, yaw], atol=1e-9)


@settings(max_examples=100, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(2, 60))
def test_sign_continuity(seed: int, n: int) -> None:
    rng = np.random.default_rng(seed)
    angle = np.cumsum(rng.uniform(0, 0.3, n))
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    smooth = np.column_stack([np.cos(angle / 2), np.outer(np.sin(angle / 2), axis)])
    flips = rng.choice([-1.0, 1.0], n)
    noisy = smooth * flips[:, None]
    noisy[rng.random(n) < 0.1] = np.nan  # lost samples are skipped
    out = continuous_sign(noisy)
    ok = np.isfinite(out[:, 0])
    np.testing.assert_array_equal(np.isnan(out), np.isnan(noisy))
    # the same rotations (q or -q) ...
    np.testing.assert_allclose(np.abs(out[ok]), np.abs(noisy[ok]))
    # ... with no hemisphere jump between consecutive valid samples
    f = out[ok]
    assert np.all(np.einsum("ij,ij->i", f[1:], f[:-1]) >= 0)
    # and the first valid sample keeps its sign
    if ok.any():
        first = int(np.flatnonzero(ok)[0])
        np.testing.assert_array_equal(out[first], noisy[first])


def test_frozen_repeats() -> None:
    pos = np.arange(30, dtype=float).reshape(10, 3)
    quat = np.tile([1.0, 0, 0, 0], (10, 1))
    pos[3:7] = pos[2]  # sample 2 then 4 copies
    frozen = detect_frozen_repeats(pos, quat, min_repeats=3)
    assert frozen.tolist() == [False] * 3 + [True] * 4 + [False] * 3
    assert not detect_frozen_repeats(pos, quat, min_repeats=5).any()
    assert detect_frozen_repeats(pos, quat, min_repeats=4).sum() == 4
    # a change in the last bit is no repeat
    pos[5, 0] = np.nextafter(pos[5, 0], np.inf)
    assert not detect_frozen_repeats(pos, quat, min_repeats=3).any()
    # NaN (lost) samples are never frozen
    nan = np.full((6, 3), np.nan)
    assert not detect_frozen_repeats(nan, np.full((6, 4), np.nan)).any()
    with pytest.raises(ValueError, match="min_repeats"):
        detect_frozen_repeats(pos, quat, min_repeats=0)


def test_tracks_with_frozen_detection_off() -> None:
    """min_repeats = 0 (csv/qtm ``min_repeats = 0``): repeated poses stay valid samples."""
    pos = np.repeat([[1.0, 2.0, 3.0]], 8, axis=0)
    quat = np.repeat([[1.0, 0.0, 0.0, 0.0]], 8, axis=0)
    stamps = np.arange(8, dtype=np.int64) * 4_000_000
    assert track_from_stamps("A", stamps, pos, quat, 0, 3).frozen.sum() == 7
    off = track_from_stamps("A", stamps, pos, quat, 0, 0)
    assert not off.frozen.any() and off.valid.all()


def test_drop_unordered() -> None:
    keep, dups, ooo = drop_unordered(np.array([0, 1, 1, 3, 2, 4, 4, 4, 5]))
    assert keep.tolist() == [True, True, False, True, False, True, False, False, True]
    assert (dups, ooo) == (3, 1)


def test_track_from_stamps() -> None:
    stamps = np.array([10, 20, 20, 30, 25, 40], dtype=np.int64) * 1_000_000
    pos = np.arange(18, dtype=float).reshape(6, 3)
    quat = np.tile([2.0, 0.0, 0.0, 0.0], (6, 1))  # not unit: normalised
    quat[3] = 0.0  # zero quaternion: lost
    tr = track_from_stamps("A", stamps, pos, quat, start_ns=5_000_000)
    np.testing.assert_array_equal(tr.t, [0.005, 0.015, 0.025, 0.035])
    assert tr.valid.tolist() == [True, True, False, True]
    np.testing.assert_array_equal(tr.quaternion[0], [1.0, 0.0, 0.0, 0.0])
    assert np.isnan(tr.position[2]).all()
    counts = tr.counts
    assert {k: counts[k] for k in ("samples", "valid", "lost", "held", "duplicates_dropped",
                                   "out_of_order_dropped")} == {
        "samples": 4, "valid": 3, "lost": 1, "held": 0, "duplicates_dropped": 1,
        "out_of_order_dropped": 1}  # fmt: skip
    assert counts["frozen_repeats"] == {"policy": "drop", "reason": "default for motion capture",
                                        "min_repeats": 3, "found": 0, "dropped_as_held": 0,
                                        "kept": 0}
    assert counts["rate_hz"] == pytest.approx(1 / 0.015)  # median of 10 ms and 20 ms steps


def track(name: str, t: list[float], x: list[float] | None = None) -> BodyTrack:
    n = len(t)
    pos = np.zeros((n, 3))
    pos[:, 0] = x if x is not None else np.arange(n)
    quat = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
    return BodyTrack(name, np.asarray(t, float), pos, quat, np.ones(n, bool))


def test_pose_table_columns_and_join() -> None:
    a = track("A", [0.0, 0.01, 0.02, 0.03])
    b = track("B", [0.0004, 0.0104, 0.0304, 0.0404], [10, 11, 13, 14])  # within 1/4 period
    df = pose_table([a, b], {"source": "x"})
    assert list(df.columns) == ["t"] + [f"{n}.{f}" for n in "AB" for f in BODY_COLUMNS]
    np.testing.assert_allclose(df["t"], [0.0, 0.01, 0.02, 0.03, 0.0404])
    np.testing.assert_array_equal(df["A.x"], [0, 1, 2, 3, np.nan])
    np.testing.assert_array_equal(df["B.x"], [10, 11, np.nan, 13, 14])
    assert np.isnan(df.loc[2, [f"B.{f}" for f in BODY_COLUMNS]].to_numpy(float)).all()
    meta = df.attrs["metadata"]
    assert meta["source"] == "x"
    assert meta["bodies"]["B"]["samples"] == 4


def test_pose_table_tolerance_and_conflicts() -> None:
    a = track("A", [0.0, 0.01, 0.02])
    b = track("B", [0.004, 0.014, 0.024])  # 4 ms off: beyond a quarter of 10 ms
    assert pose_table([a, b], {}).shape[0] == 6
    assert pose_table([a, b], {}, tolerance=0.005).shape[0] == 3
    # a body never gets two samples in one row, whatever the tolerance
    c = track("C", [0.0, 0.001, 0.002])
    df = pose_table([c], {}, tolerance=0.01)
    assert df.shape[0] == 3
    np.testing.assert_array_equal(df["C.x"], [0, 1, 2])


@settings(max_examples=50, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_pose_table_keeps_every_sample(seed: int) -> None:
    rng = np.random.default_rng(seed)
    tracks = []
    for name in "ABC":
        n = int(rng.integers(1, 30))
        t = np.cumsum(rng.uniform(0.001, 0.02, n))
        tracks.append(track(name, list(t), list(rng.normal(size=n))))
    df = pose_table(tracks, {})
    assert np.all(np.diff(df["t"].to_numpy()) > 0)
    for tr in tracks:
        got = df[f"{tr.name}.x"].to_numpy()
        np.testing.assert_array_equal(got[~np.isnan(got)], tr.position[:, 0])


def test_invalid_samples_are_nan_in_the_table() -> None:
    a = track("A", [0.0, 0.01, 0.02])
    a = BodyTrack("A", a.t, a.position, a.quaternion, np.array([True, False, True]))
    df = pose_table([a], {})
    assert df.loc[1, [f"A.{f}" for f in BODY_COLUMNS]].isna().all()
    assert df.attrs["metadata"]["bodies"]["A"]["lost"] == 1


def test_body_track_checks() -> None:
    with pytest.raises(ValueError, match="strictly increasing"):
        track("A", [0.0, 0.0])
    with pytest.raises(ValueError, match=r"position has shape \(2, 2\), expected \(2, 3\)"):
        BodyTrack("A", np.zeros(2), np.zeros((2, 2)), np.zeros((2, 4)), np.ones(2, bool))
    with pytest.raises(ValueError, match="unique"):
        pose_table([track("A", [0.0]), track("A", [1.0])], {})


def test_empty_table() -> None:
    df = pose_table([track("A", [])], {})
    assert df.shape == (0, 11)


def test_track_without_copy_equals_copy() -> None:
    """copy=False (the caller's own arrays, modified in place) gives the same track."""
    rng = np.random.default_rng(3)
    n = 200
    pos = rng.normal(size=(n, 3))
    quat = rng.normal(size=(n, 4))  # not unit: normalised; some NaN: lost
    quat[[5, 17]] = np.nan
    pos[40:45] = pos[39]
    quat[40:45] = quat[39]  # a frozen run
    stamps = np.arange(n, dtype=np.int64) * 4_000_000
    ref = track_from_stamps("A", stamps, pos, quat, 0)
    got = track_from_stamps("A", stamps, pos.copy(), quat.copy(), 0, copy=False)
    for a, b in [(ref.position, got.position), (ref.quaternion, got.quaternion)]:
        assert np.array_equal(a, b, equal_nan=True)
    assert np.array_equal(ref.valid, got.valid) and ref.counts == got.counts
    assert ref.counts["held"] == 5 and ref.counts["lost"] == 2


def test_table_euler_in_chunks_equals_formula() -> None:
    """The table's in-place Euler angles (in cache-sized steps) are bit-identical to the
    formula of rpy_from_quat written out with numpy temporaries."""
    rng = np.random.default_rng(11)
    n = 40_000  # more than two steps
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    tr = track_from_stamps("A", np.arange(n, dtype=np.int64) * 4_000_000, rng.normal(size=(n, 3)),
                           q, 0)  # fmt: skip
    df = pose_table([tr], {})
    w, x, y, z = (tr.quaternion[:, j] for j in range(4))
    want = {
        "roll": np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y)),
        "pitch": np.arcsin(np.clip(2.0 * (w * y - z * x), -1.0, 1.0)),
        "yaw": np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)),
    }
    for j, (key, val) in enumerate(want.items()):
        assert np.array_equal(df[f"A.{key}"].to_numpy(), val), key
        assert np.array_equal(rpy_from_quat(tr.quaternion, unit=True)[:, j], val), key
