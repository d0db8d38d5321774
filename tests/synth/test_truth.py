"""The generated data carry the truth that truth.toml and README.md state.

Measured from the written files: release angle, period and equilibrium of each free-decay
run, the tracking-frame offset of the hydrodynamic runs, the PWM step, the dropout and
frozen-repeat counts; plus the truth model's building blocks.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from scipy.signal import butter, sosfiltfilt

from model.rotation import (
    quat_conjugate,
    quat_from_rpy,
    quat_multiply,
    rotation_matrix,
    rpy_from_quat,
)
from pipeline.synth.truth import oscillation_period


def _poses(path: Path, topic: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(header stamps ns, positions, quaternions wxyz) of a PoseStamped topic, via rosbags."""
    from rosbags.highlevel import AnyReader

    stamps, pos, quat = [], [], []
    with AnyReader([path]) as reader:
        conns = [c for c in reader.connections if c.topic == topic]
        for conn, _, raw in reader.messages(connections=conns):
            m = reader.deserialize(raw, conn.msgtype)
            stamps.append(m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec)
            p, o = m.pose.position, m.pose.orientation
            pos.append([p.x, p.y, p.z])
            quat.append([o.w, o.x, o.y, o.z])
    return np.array(stamps), np.array(pos), np.array(quat)


def _hydrostatic(truth: dict) -> list[str]:
    return [r for r, d in truth["runs"].items() if d["kind"] == "hydrostatic"]


def test_hydrostatic_release_angle_and_period_from_the_poses(small_campaign: Path,
                                                             truth: dict) -> None:
    for run in _hydrostatic(truth):
        d = truth["runs"][run]
        stamps, _, quat = _poses(small_campaign / d["file"], "/qualisys/A/pose")
        t = (stamps - stamps[0]) / 1e9
        ok = np.all(np.isfinite(quat), axis=1)
        t, quat = t[ok], quat[ok]
        roll = np.degrees(rpy_from_quat(quat)[:, 0])
        held = t < d["release_time_s"] - 0.05
        # held still: the mean roll is the release angle (noise 0.1 deg / sqrt(n))
        assert roll[held].mean() == pytest.approx(d["release_roll_deg"]["A"], abs=0.03)
        assert roll[held].std() == pytest.approx(0.1, rel=0.3)
        assert abs(d["release_offset_deg"]) >= 10.0
        # after the release: the period of the (filtered) oscillation about -45 deg
        after = t > d["release_time_s"]
        uniform = np.arange(t[after][0], t[after][-1], 1 / 250)
        r = np.interp(uniform, t[after], roll[after])
        smooth = sosfiltfilt(butter(4, 2.0, fs=250, output="sos"), r)
        period = oscillation_period(uniform, smooth, d["equilibrium_roll_deg"]["A"])
        assert period == pytest.approx(d["period_s"], rel=0.005), run
        # within 4 % of the small-angle pendulum of the truth: T = 2 pi sqrt(I / k)
        assert period == pytest.approx(_small_angle_period(truth), rel=0.04), run
        # B is A rolled +90 deg at release
        _, _, qb = _poses(small_campaign / d["file"], "/qualisys/B/pose")
        roll_b = np.degrees(rpy_from_quat(qb[np.all(np.isfinite(qb), axis=1)][:50])[:, 0])
        assert roll_b.mean() == pytest.approx(d["release_roll_deg"]["A"] + 90.0, abs=0.1)


def _small_angle_period(truth: dict) -> float:
    """Roll about the rod's normal of two Table I spheres 0.298 m either side of the centre:
    I = 2 (m + Y_vdot) d^2 + 2 I_xx + I_rod, k = 2 BG (W + extra buoyancy) cos 45 deg."""
    rod = truth["rod"]
    d = rod["length_m"] / 2
    inertia = 2 * (14.0 + 7.06) * d**2 + 2 * 0.13 + rod["mass_kg"] * rod["length_m"] ** 2 / 12
    k = 2 * 0.0114 * (14.0 * 9.80665 + rod["extra_buoyancy_per_module_n"]) * math.cos(math.pi / 4)
    return 2 * math.pi * math.sqrt(inertia / k)


def test_frame_offset_recovered_from_the_rest_segment(small_campaign: Path, truth: dict) -> None:
    for run in ("hydrodynamic_identical", "hydrodynamic_small"):
        d = truth["runs"][run]
        stamps, pos, quat = _poses(small_campaign / d["file"], "/qualisys/A/pose")
        t = (stamps - stamps[0]) / 1e9
        rest = (t < d["onset_time_s"] - 0.1) & np.all(np.isfinite(quat), axis=1)
        q = quat[rest] * np.sign(quat[rest][:, :1])
        q_m = q.mean(axis=0)
        q_m /= np.linalg.norm(q_m)
        # the truth at rest: A at its initial pose in NED
        q_n = quat_from_rpy(0.0, 0.0, math.radians(d["initial_yaw_deg"]))
        q_off = quat_multiply(q_m, quat_conjugate(q_n))
        rpy = np.degrees(rpy_from_quat(q_off))
        assert rpy == pytest.approx(d["frame_offset"]["rpy_deg"], abs=0.02), run
        # translation with the stated rotation (a 0.01 deg error is 1 mm at 6 m range)
        p_n = np.array(d["initial_position_m"])
        r_off = rotation_matrix(np.array(d["frame_offset"]["quaternion"]))
        shift = pos[rest].mean(axis=0) - r_off @ p_n
        assert shift == pytest.approx(d["frame_offset"]["translation_m"], abs=2e-4), run


def test_pwm_topic_records_the_step(small_campaign: Path, truth: dict) -> None:
    from rosbags.highlevel import AnyReader

    for run in ("hydrodynamic_identical", "hydrodynamic_small"):
        d = truth["runs"][run]
        times, values = [], []
        with AnyReader([small_campaign / d["file"]]) as reader:
            conns = [c for c in reader.connections if c.topic == "/thrusters/pwm"]
            assert conns[0].msgtype == "std_msgs/msg/Float32MultiArray"
            for conn, t, raw in reader.messages(connections=conns):
                times.append(t)
                values.append(reader.deserialize(raw, conn.msgtype).data.tolist())
        v = np.array(values)
        t = (np.array(times) - times[0]) / 1e9 + d["pwm"]["first_sample_s"]
        assert v.shape[1] == 2 and np.all(v[:, 0] == v[:, 1])
        assert np.median(np.diff(t)) == pytest.approx(1 / 50, rel=1e-6)
        on = t[np.argmax(v[:, 0] > 1500)]
        assert d["onset_time_s"] <= on < d["onset_time_s"] + 0.02
        assert set(np.unique(v[:, 0])) == {1500.0, d["pwm"]["steps"][1][1]}


def test_dropout_and_frozen_counts(small_campaign: Path, truth: dict) -> None:
    """Missing messages, NaN poses and frozen repeats are where truth.toml says."""
    for d in truth["runs"].values():
        if "artifacts" not in d:
            continue
        a = d["artifacts"]
        n = round(d["duration_s"] * 250)
        for body in ("A", "B"):
            stamps, pos, _ = _poses(small_campaign / d["file"], f"/qualisys/{body}/pose")
            mine = [i for i in a["intervals"] if i["body"] == body]
            missing = sum(i["samples"] for i in mine if i["kind"] == "missing")
            nan = sum(i["samples"] for i in mine if i["kind"] == "nan")
            frozen = sum(i["samples"] for i in mine if i["kind"] == "frozen")
            assert stamps.size == n - missing
            assert int(np.isnan(pos[:, 0]).sum()) == nan
            same = np.all(pos[1:] == pos[:-1], axis=1)
            assert int(same.sum()) == frozen
            assert np.all(np.diff(stamps) > 0)
        assert a["missing_samples"] + a["nan_samples"] + a["frozen_samples"] > 0


def test_every_file_opens_with_the_ingest_stage(small_campaign: Path, truth: dict) -> None:
    from pipeline.core.manifest import load_campaign
    from pipeline.ingest.dispatch import ingest_run

    c = load_campaign(small_campaign)
    for run in c.runs.values():
        d = truth["runs"][run.name]
        if run.kind == "thrust":
            table = ingest_run(c, run.name, "loadcell").table
            assert len(table) == d["samples"]
            continue
        table = ingest_run(c, run.name, "mocap").table
        span = table["t"].iloc[-1] - table["t"].iloc[0]
        assert span == pytest.approx(d["duration_s"], abs=0.01)
        for body in ("A", "B"):
            bad = int(table[f"{body}.x"].isna().sum())
            mine = [i for i in d["artifacts"]["intervals"] if i["body"] == body]
            lost = sum(i["samples"] for i in mine)
            # every lost, NaN or frozen sample is invalid in the ingested table
            assert lost <= bad <= lost + len(mine), (run.name, body)
        if run.kind == "hydrodynamic":
            pwm = ingest_run(c, run.name, "pwm").table
            assert list(pwm.columns) == ["t", "A.T1", "B.T1"]
            assert pwm["A.T1"].max() == d["pwm"]["steps"][1][1]


def test_thrust_logs_give_the_true_curve(small_campaign: Path, truth: dict) -> None:
    """Tared plateau means of the ingested load-cell table match the true thrust."""
    from pipeline.core.manifest import load_campaign
    from pipeline.ingest.dispatch import ingest_run

    c = load_campaign(small_campaign)
    rig = truth["loadcell_rig"]
    for run in ("thrust_standard", "thrust_small", "thrust_standard_updown"):
        d = truth["runs"][run]
        table = ingest_run(c, run, "loadcell").table
        t, thrust = table["t"].to_numpy(), table["thrust"].to_numpy()
        tare = rig["tare_segment_s"]
        dwell = (d["duration_s"] - tare) / len(d["levels_us"])
        for k, (pwm, f_true) in enumerate(zip(d["levels_us"], d["plateau_thrust_n"],
                                              strict=True)):
            sel = (t >= tare + k * dwell + 1.0) & (t < tare + (k + 1) * dwell)
            assert np.all(table["pwm"].to_numpy()[sel] == pwm)
            n = sel.sum()
            # per-sample sigma of the sum: 3 cells x (4 counts, 4 % of the share) + tare error
            sigma = math.sqrt(3 * (rig["noise_counts"] * rig["scale_n_per_count"]) ** 2
                              + sum((0.04 * s * f_true) ** 2 for s in rig["shares"]))
            tol = 5 * sigma / math.sqrt(n) + 5 * sigma / math.sqrt(tare * 200) + 0.01
            assert thrust[sel].mean() == pytest.approx(f_true, abs=tol), (run, pwm)
        assert d["reverse"] == (run == "thrust_standard_updown")


def test_the_truth_differs_from_the_model(small_campaign: Path, truth: dict) -> None:
    """The lab's model released like hydrostatic_1 decays differently from the recorded run
    (rod, damping factors), but stays a fair description (same equilibrium and period
    within a few per cent)."""
    import dataclasses

    import model

    d = truth["runs"]["hydrostatic_1"]
    nominal = model.load_scenario(small_campaign / "scenarios/hydrostatic.toml")
    q0 = quat_from_rpy(*np.radians([d["release_roll_deg"]["A"], 0.0, d["release_yaw_deg"]]))
    start = {"A": model.InitialState(np.array(d["release_position_m"]), q0, np.zeros(6))}
    duration = d["duration_s"] - d["release_time_s"] - 0.1
    sim = model.simulate(dataclasses.replace(nominal, initial=start), duration=duration,
                         rate=250.0)
    roll_model = np.degrees(sim["A.roll"].to_numpy())
    stamps, _, quat = _poses(small_campaign / d["file"], "/qualisys/A/pose")
    t = (stamps - stamps[0]) / 1e9 - d["release_time_s"]
    ok = np.all(np.isfinite(quat), axis=1) & (t >= 0)
    roll_data = np.interp(sim["t"].to_numpy(), t[ok], np.degrees(rpy_from_quat(quat[ok])[:, 0]))
    rms = float(np.sqrt(np.mean((roll_data - roll_model) ** 2)))
    assert 0.3 < rms < 5.0  # deg: visibly different, not a different system
    period_model = oscillation_period(sim["t"].to_numpy(), roll_model, -45.0)
    assert period_model == pytest.approx(d["period_s"], rel=0.03)
    assert period_model != pytest.approx(d["period_s"], rel=1e-3)
