"""A small, realistic processed campaign for the report tests.

Built once per session in a temporary folder through pipeline.core.io, in the layout of
docs/formats.md: a manifest with two vehicles, hydrostatic runs (one named
``<script>alert(1)</script>``), a hydrodynamic run and two thrust runs; pose tables at
250 Hz (measured, in a tracking frame offset by a known rigid transform) and 50 Hz
(simulated); comparison, thrust-fit and summary JSON documents with fixed numbers.

The simulated tables' joint loads (``rod.fx .. rod.mz``) are the model's own
(:func:`model.simulate` of the fixture's scenario): hydrostatic_1 at rest in its
equilibrium (A rolled -45 deg, the rod holding B B G sin 45 deg), the other hydrostatic runs
released 10 and 20 deg off it, the hydrodynamic run from its scenario's start.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import model
from pipeline.cli import main
from pipeline.core.io import Provenance, write_json, write_table
from pipeline.core.manifest import load_campaign, run_slug

XSS = "<script>alert(1)</script>"
CAMPAIGN = "labweek"

MANIFEST = f"""
[campaign]
name = "lab week & <friends>"
description = "Synthetic week <b>not bold</b>"
synthetic = true

[vehicles.standard]
params = "vehicles/standard.toml"
description = "14 kg sphere, one T200"

[vehicles.small]
params = "vehicles/small.toml"
description = "smaller sphere"

[runs.hydrostatic_1]
kind = "hydrostatic"
files = ["hydrostatic_1.bag"]
scenario = "scenarios/hydrostatic.toml"
bodies = {{ A = "/qualisys/A/pose", B = "/qualisys/B/pose" }}
notes = "first <i>release</i>"

[runs.hydrostatic_2]
kind = "hydrostatic"
files = ["hydrostatic_2.bag"]
scenario = "scenarios/hydrostatic.toml"
bodies = {{ A = "/qualisys/A/pose", B = "/qualisys/B/pose" }}

[runs."{XSS}"]
kind = "hydrostatic"
files = ["hydrostatic_3.bag"]
scenario = "scenarios/hydrostatic.toml"
bodies = {{ A = "/qualisys/<img src=x onerror=alert(2)>", B = "/qualisys/B/pose" }}
notes = "<script>alert(3)</script>"

[runs.hydrodynamic_identical]
kind = "hydrodynamic"
files = ["hydrodynamic_identical.mcap"]
scenario = "scenarios/hydrodynamic.toml"
bodies = {{ A = "/qualisys/A/pose", B = "/qualisys/B/pose" }}
pwm_topic = "/thrusters/pwm"
pwm_channels = ["A.T1", "B.T1"]
thrust_fits = {{ "A.T1" = "thrust_standard", "B.T1" = "thrust_standard" }}

[runs.thrust_standard]
kind = "thrust"
vehicle = "standard"
files = ["thrust_standard.csv"]

[runs.thrust_small]
kind = "thrust"
vehicle = "small"
files = ["thrust_small.csv"]
"""

STANDARD = """
name = "standard"
mass = 14.0
inertia = [0.13, 0.16, 0.15]
added_mass = [7.06, 7.06, 7.06, 0.0, 0.0, 0.0]
r_g = [0.0, 0.0, 0.0]
r_b = [0.0, 0.0, -0.0114]

[linear_damping]
X_u = 0.67
Y_v = 0.67
Z_w = 0.67
K_p = 0.048
M_q = 0.048
N_r = 0.048

[quadratic_damping]
X_uu = 3.8
Y_vv = 3.8
Z_ww = 3.8
K_pp = 0.0082
M_qq = 0.0082
N_rr = 0.0082

[[thrusters]]
name = "T1"
position = [0.0, 0.0, 0.0]
direction = [1.0, 0.0, 0.0]
K_L = 3.123e-2
K_Q = 2.52e-4
"""

SMALL = STANDARD.replace('name = "standard"', 'name = "small"').replace(
    "mass = 14.0", "mass = 9.5").replace("inertia = [0.13, 0.16, 0.15]",
                                          "inertia = [[0.08, 0, 0], [0, 0.09, 0], [0, 0, 0.085]]")

HYDROSTATIC = """
duration = 40.0
rate = 50.0
[modules.A]
params = "../vehicles/standard.toml"
[modules.B]
params = "../vehicles/standard.toml"
[[joints]]
name = "rod"
a = "A"
b = "B"
r_a = [0.0, 0.596, 0.0]
r_b = [0.0, 0.0, 0.0]
rpy_rel_deg = [90.0, 0.0, 0.0]
[initial.A]
position = [0.0, 0.0, 1.0]
rpy_deg = [0.0, 0.0, 0.0]
"""

HYDRODYNAMIC = """
duration = 20.0
rate = 50.0
[modules.A]
params = "../vehicles/standard.toml"
mass = 14.3
[modules.A.quadratic_damping]  # an inline table replaces the file's (model.load_scenario)
X_uu = 3.8
Y_vv = 18.9
Z_ww = 3.8
K_pp = 0.0082
M_qq = 0.0082
N_rr = 0.0082
[modules.B]
params = "../vehicles/standard.toml"
[[joints]]
name = "rod"
a = "A"
b = "B"
r_a = [0.0, 0.596, 0.0]
r_b = [0.0, 0.0, 0.0]
rpy_rel_deg = [0.0, 0.0, 0.0]
[initial.A]
position = [0.0, 0.0, 1.0]
rpy_deg = [0.0, 0.0, 0.0]
"""

#: The injected tracking-frame offset: p^t = R p^n + T (yaw 30 deg about z).
OFFSET_YAW_DEG = 30.0
OFFSET_T = (0.25, -0.1, 0.05)


@dataclass(frozen=True)
class Fixture:
    """The built campaign: manifest, processed folder, and the numbers written."""

    root: Path
    manifest: Path
    processed: Path
    comparisons: dict[str, dict]
    fits: dict[str, dict]
    summary: dict


def _quat_z(psi: np.ndarray | float) -> np.ndarray:
    psi = np.asarray(psi, float)
    return np.stack([np.cos(psi / 2), 0 * psi, 0 * psi, np.sin(psi / 2)], axis=-1)


def _quat_x(phi: np.ndarray) -> np.ndarray:
    return np.stack([np.cos(phi / 2), np.sin(phi / 2), 0 * phi, 0 * phi], axis=-1)


def _qmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack([aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw],
                    axis=-1)


def _rpy(q: np.ndarray) -> np.ndarray:
    w, x, y, z = np.moveaxis(q, -1, 0)
    return np.stack([np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y)),
                     np.arcsin(np.clip(2 * (w * y - z * x), -1, 1)),
                     np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))], axis=-1)


def pose_table(t: np.ndarray, roll: dict[str, np.ndarray], pos: dict[str, np.ndarray],
               offset: bool = False) -> pd.DataFrame:
    """A pose table; with ``offset`` it is seen from the tracking frame (yaw 30 deg, T)."""
    cols: dict[str, np.ndarray] = {"t": t}
    psi = math.radians(OFFSET_YAW_DEG)
    R = np.array([[math.cos(psi), -math.sin(psi), 0], [math.sin(psi), math.cos(psi), 0],
                  [0, 0, 1]])
    for b in roll:
        q = _quat_x(roll[b])
        p = pos[b]
        if offset:
            q = _qmul(_quat_z(psi)[None, :], q)
            p = p @ R.T + np.asarray(OFFSET_T)
        e = _rpy(q)
        for i, c in enumerate("xyz"):
            cols[f"{b}.{c}"] = p[:, i]
        for i, c in enumerate(("qw", "qx", "qy", "qz")):
            cols[f"{b}.{c}"] = q[:, i]
        for i, c in enumerate(("roll", "pitch", "yaw")):
            cols[f"{b}.{c}"] = e[:, i]
    return pd.DataFrame(cols)


def _decay(t: np.ndarray, amp: float, period: float, eq: float) -> np.ndarray:
    return eq + amp * np.exp(-0.08 * t) * np.cos(2 * np.pi * t / period)


def _comparison(name: str, kind: str, seed: int, t_event: float) -> dict:
    """A complete comparison document (pipeline.compare.result, schema_version 1)."""
    rng = np.random.default_rng(seed)
    channels = {}
    for b in ("A", "B"):
        for c in ("x", "y", "z"):
            mse = float(rng.uniform(1e-6, 5e-5))
            channels[f"{b}.{c}"] = {"mse": mse, "rmse": math.sqrt(mse), "unit": "m",
                                    "mse_unit": "m^2", "bias": 0.0}
        for c in ("roll", "pitch", "yaw"):
            mse = float(rng.uniform(5e-4, 8e-3))
            channels[f"{b}.{c}"] = {"mse": mse, "rmse": math.sqrt(mse), "unit": "rad",
                                    "mse_unit": "rad^2", "bias": 0.0}
    pos = float(np.mean([v["mse"] for v in channels.values() if v["unit"] == "m"]))
    ang = float(np.mean([v["mse"] for v in channels.values() if v["unit"] == "rad"]))
    psi = math.radians(OFFSET_YAW_DEG)
    broken = name == XSS
    event = "release" if kind == "hydrostatic" else "onset"

    def pair(m, s):
        return {"measured": m, "simulated": s}

    return {
        "schema_version": 1,
        "run": name, "kind": kind, "bodies": ["A", "B"],
        "window": {"start": 0.0, "end": 30.0, "unit": "s", "reference": event,
                   "samples": 7500, "record_samples_without_pose": 0,
                   "time_base": "measured samples"},
        "time_alignment": {"event": event, "t_event": t_event,
                           "method": "angular-rate threshold <0.5 rad/s>",
                           "from_manifest": False, "detected": None, "manifest": None,
                           "signal": "", "threshold": None, "warnings": []},
        "frame_alignment": {"method": "umeyama-rigid", "description": "least squares",
                            "quaternion": [math.cos(psi / 2), 0.0, 0.0, math.sin(psi / 2)],
                            "rpy_deg": [0.0, 0.0, OFFSET_YAW_DEG], "angle_deg": OFFSET_YAW_DEG,
                            "translation_m": list(OFFSET_T), "rms_residual_m": 0.0012,
                            "window": [0.0, 30.0], "samples": 15000,
                            "tilt_used_by_simulation": {
                                "method": "static: level", "quaternion": [1.0, 0.0, 0.0, 0.0],
                                "rpy_deg": [0.0, 0.0, 0.0], "translation_m": [0.0, 0.0, 0.0],
                                "angle_deg": 0.0}},
        "channels": channels,
        "mse": ({"position_m2": pos, "angle_rad2": ang, "primary": ang, "primary_unit": "rad^2",
                 "primary_channels": ["A.roll", "B.roll"],
                 "primary_definition": "mean MSE of the free-decay channels, rad^2"}
                if kind == "hydrostatic" else
                {"position_m2": pos, "angle_rad2": ang, "primary": pos, "primary_unit": "m^2",
                 "primary_channels": [f"{b}.{c}" for b in "AB" for c in "xyz"],
                 "primary_definition": "mean MSE of the position channels, m^2"}),
        "warnings": ["joint rod (A-B) did not hold: <b>broken</b>"] if broken else [],
        "free_decay": {"A.roll": {"period_s": pair(4.1, 4.0),
                                  "period_zero_crossings_s": pair(None, None),
                                  "log_decrement": pair(0.31, 0.27),
                                  "log_decrement_peaks": pair(None, None),
                                  "equilibrium_rad": pair(0.78, 0.785),
                                  "fit_rms_rad": pair(None, None),
                                  "method": "damped-sinusoid fit"}},
        "joint_integrity": {"A-B": {
            "joint": "rod", "bodies": ["A", "B"],
            "distance_m": {"mean": 0.5962, "std": 0.0005, "max_dev": 0.0821 if broken else 0.0021,
                           "max_dev_raw": 0.09 if broken else 0.003,
                           "nominal": 0.596, "offset_from_nominal": 0.0002, "drift": 0.0001},
            "relative_angle_deg": {"mean_dev": 0.1, "std": 0.05, "max_dev": 0.31,
                                   "max_dev_raw": 0.5, "from_nominal": 0.2, "drift": 0.01},
            "thresholds": {"distance_m": 0.01, "angle_deg": 2.0, "smooth_s": 0.25},
            "ok": not broken}},
        "units": {"position": "m", "angle": "rad", "mse_position": "m^2", "mse_angle": "rad^2",
                  "time": "s"},
    }


def _fit(run: str, vehicle: str, kl: float, kq: float, seed: int) -> dict:
    """A thrust-fit document in the thrust stage's format (pipeline.thrust.document)."""
    rng = np.random.default_rng(seed)
    plateaus, residuals = [], []
    for i, pwm in enumerate(range(1520, 1701, 20)):
        n = pwm - 1500.0
        f = kl * n + kq * n * n
        mean = f + float(rng.normal(0, 0.05))
        t0 = 20.0 + 30.0 * i
        plateaus.append({"pwm": float(pwm), "mean": mean, "std": 0.2, "se": 0.02,
                         "samples": 4800, "n_eff": 100.0, "t_step": t0, "t_start": t0 + 5,
                         "t_end": t0 + 30, "t_stop": t0 + 30, "direction": "up", "index": i,
                         "used": True})
        residuals.append({"pwm": float(pwm), "residual": mean - f, "point": i,
                          "curve": "both"})
    cov = [[(kl * 0.013) ** 2, -1e-9], [-1e-9, (kq * 0.04) ** 2]]
    return {
        "run": run, "vehicle": vehicle, "source": f"processed/{run}/loadcell_filtered.parquet",
        "source_sha256": "0" * 64,
        "model": "f = K_L m + K_Q |m| m, m = sign(n) max(|n| - deadband, 0), n = PWM - neutral",
        "deadband_form": "shifted",
        "K_L": kl, "K_Q": kq, "K_L_se": kl * 0.013, "K_Q_se": kq * 0.04,
        "K_L_ci95": [kl * 0.974, kl * 1.026], "K_Q_ci95": [kq * 0.92, kq * 1.08],
        "offset": 0.012, "offset_se": 0.004,
        "R2": 0.9921, "rmse": 0.051, "chi2_red": 1.1, "dof": 8, "aic": -40.5,
        "covariance": {"params": ["K_L", "K_Q"], "matrix": cov},
        "neutral_pwm": 1500.0, "deadband": 0.0, "deadband_range": None,
        "deadband_method": "given", "pwm_range": [1520.0, 1700.0], "weighted": True,
        "separate_reverse": False, "reverse": None, "points": 10,
        "plateaus": plateaus, "residuals": residuals, "hysteresis": [],
        "alternatives": {"K_L n + K_Q |n| n": {"K_L": kl, "K_Q": kq, "aic": -40.5,
                                               "R2": 0.9921, "rmse": 0.051},
                         "K |n| n": {"K": 0.0004, "aic": -20.25, "R2": 0.95, "rmse": 0.2}},
        "preferred": "K_L n + K_Q |n| n",
        "notes": ["tare from the first 20 s <no thrust>"],
    }


#: A's roll offset from the hydrostatic equilibrium (-45 deg) each hydrostatic run starts at.
RELEASE_OFFSET_DEG = {"hydrostatic_1": 0.0, "hydrostatic_2": 10.0, XSS: 20.0}


def joint_loads(scenario: Path, run: str, ts: np.ndarray) -> dict[str, np.ndarray]:
    """The model's joint-load columns for a fixture run, at the times ``ts`` (s)."""
    import dataclasses

    from model.rotation import quat_from_rpy

    sc = model.load_scenario(scenario)
    if run in RELEASE_OFFSET_DEG:
        roll = math.radians(-45.0 + RELEASE_OFFSET_DEG[run])
        sc = dataclasses.replace(sc, initial={"A": model.InitialState(
            [0.0, 0.0, 1.0], quat_from_rpy(roll, 0.0, 0.0))})
    table = model.simulate(sc, float(ts[-1]), 1.0 / float(ts[1] - ts[0]))
    assert len(table) == len(ts)
    return {c: table[c].to_numpy(float) for c in table.columns if c.startswith("rod.")}


def build(root: Path) -> Fixture:
    """Write the campaign and its processed outputs under ``root``."""
    raw = root / "raw" / CAMPAIGN
    (raw / "vehicles").mkdir(parents=True)
    (raw / "scenarios").mkdir()
    (raw / "campaign.toml").write_text(MANIFEST)
    (raw / "vehicles" / "standard.toml").write_text(STANDARD)
    (raw / "vehicles" / "small.toml").write_text(SMALL)
    (raw / "scenarios" / "hydrostatic.toml").write_text(HYDROSTATIC)
    (raw / "scenarios" / "hydrodynamic.toml").write_text(HYDRODYNAMIC)
    for f in ("hydrostatic_1.bag", "hydrostatic_2.bag", "hydrostatic_3.bag",
              "hydrodynamic_identical.mcap", "thrust_standard.csv", "thrust_small.csv"):
        (raw / f).write_bytes(b"raw")
    processed = root / "processed"
    campaign = load_campaign(raw)
    comparisons, fits = {}, {}
    t_event = 3.0
    for i, run in enumerate(campaign.runs.values()):
        d = processed / CAMPAIGN / run_slug(run.name)
        prov = Provenance("fixture", (str(raw / "campaign.toml"),), {"seed": i})
        if run.kind == "thrust":
            kl, kq = (3.123e-2, 2.52e-4) if run.vehicle == "standard" else (2.9e-2, 2.3e-4)
            fit = _fit(run.name, run.vehicle, kl, kq, seed=10 + i)
            write_json(d / "thrust_fit.json", fit, prov, kind="thrust_fit")
            t = np.arange(0, 350, 1 / 200)
            pwm = np.where(t < 20, 1500.0, 1520.0 + 20 * np.floor((t - 20) / 30).clip(0, 9))
            n = pwm - 1500
            lc = pd.DataFrame({"t": t, "pwm": pwm, "cell_1": n * kl / 3, "cell_2": n * kl / 3,
                               "cell_3": n * kl / 3, "thrust": kl * n + kq * n * n})
            write_table(d / "loadcell_filtered.parquet", lc, prov, {"absolute_start": 0.0})
            fits[run.name] = fit
            continue
        period = 4.0 if run.kind == "hydrostatic" else 8.0
        tm = np.arange(0.0, 36.0, 1 / 250)
        ts = np.arange(0.0, 30.0 + 1e-9, 1 / 50)
        ys = np.arange(len(ts)) * 0.0
        sim = pose_table(
            ts, {"A": _decay(ts, 0.3, period, 0.78), "B": _decay(ts, 0.3, period, 0.78 - 1.5708)},
            {"A": np.stack([0.01 * ts, ys, 1.0 + ys], -1),
             "B": np.stack([0.01 * ts, 0.596 + ys, 1.0 + ys], -1)})
        sim = sim.assign(**joint_loads(run.scenario, run.name, ts))
        tr = tm - t_event
        rng = np.random.default_rng(i)
        hold = np.clip(tr, 0, None)
        mroll_a = _decay(hold, 0.31, period * 1.02, 0.78) + rng.normal(0, 0.005, len(tm))
        mroll_b = _decay(hold, 0.31, period * 1.02, 0.78 - 1.5708) + rng.normal(0, 0.005, len(tm))
        zs = tm * 0.0
        meas = pose_table(tm, {"A": mroll_a, "B": mroll_b},
                          {"A": np.stack([0.01 * hold, zs, 1.0 + zs], -1),
                           "B": np.stack([0.01 * hold, 0.596 + zs, 1.0 + zs], -1)},
                          offset=True)
        write_table(d / "sim.parquet", sim, prov, {"modules": ["A", "B"], "joints": ["rod"]})
        write_table(d / "mocap_filtered.parquet", meas, prov, {"absolute_start": 1.7e9})
        comp = _comparison(run.name, run.kind, seed=i, t_event=t_event)
        write_json(d / "comparison.json", comp, prov, kind="comparison")
        comparisons[run.name] = comp
    def table(kind: str, unit: str) -> dict:
        names = [n for n, c in comparisons.items() if c["kind"] == kind]
        vals = [comparisons[n]["mse"]["primary"] for n in names]
        return {"metric": "primary", "kind": kind, "unit": unit, "definition": "mean MSE",
                "columns": names, "runs": {n: comparisons[n]["mse"]["primary"] for n in names},
                "n": len(vals), "mean": float(np.mean(vals)),
                "std": float(np.std(vals, ddof=1)) if len(vals) > 1 else None,
                "spread": "sample std (ddof=1)"}

    summary = {
        "campaign": CAMPAIGN, "synthetic": True,
        "runs": {n: {"kind": c["kind"], "slug": run_slug(n),
                     "comparison": f"processed/{CAMPAIGN}/{run_slug(n)}/comparison.json"}
                 for n, c in comparisons.items()},
        "mse_table": table("hydrostatic", "rad^2"),
        "paper_table_ii": {"values": [0.002, 0.0042, 0.0038, 0.0154, 0.0064], "unit": "rad^2"},
        "mse_table_hydrodynamic": table("hydrodynamic", "m^2"),
        "thrust_fits": {n: {"vehicle": f["vehicle"], "K_L": f["K_L"], "K_Q": f["K_Q"],
                            "R2": f["R2"]} for n, f in fits.items()},
    }
    write_json(processed / CAMPAIGN / "summary.json", summary,
               Provenance("fixture", (str(raw / "campaign.toml"),)), kind="summary")
    return Fixture(root, raw / "campaign.toml", processed, comparisons, fits, summary)


@pytest.fixture(scope="session")
def labweek(tmp_path_factory: pytest.TempPathFactory) -> Fixture:
    """The campaign, built once per test session (treat as read-only)."""
    return build(tmp_path_factory.mktemp("labweek"))


@pytest.fixture(scope="session")
def built(labweek, tmp_path_factory):
    """Run pages, index and paper exports written by the CLI into a fresh reports/."""
    out = tmp_path_factory.mktemp("reports") / "labweek"
    c = load_campaign(labweek.manifest)
    for run in c.runs.values():
        assert main(["report-run", str(labweek.manifest), run.name, "--processed",
                     str(labweek.processed), "--out", str(out / "runs" / f"{run.slug}.html")]) == 0
    assert main(["report-campaign", str(labweek.manifest), "--processed", str(labweek.processed),
                 "--out", str(out / "index.html")]) == 0
    assert main(["report-paper", str(labweek.manifest), "--processed", str(labweek.processed),
                 "--out", str(out / "paper" / "MANIFEST.json")]) == 0
    return out
