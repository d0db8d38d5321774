"""Assemble a synthetic campaign folder: the runs, campaign.toml, truth.toml and README.md.

:func:`generate_campaign` writes everything into a temporary sibling folder and renames it
into place at the end, so an interrupted run never leaves half a campaign. The same seed
and config give byte-identical files (no wall-clock time, UUID or host name is written).
"""

from __future__ import annotations

import dataclasses
import datetime as dt
import math
import os
import shutil
import tempfile
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

import model
from model.rotation import quat_from_rpy, rpy_from_quat
from pipeline.core.stages import HYDRODYNAMIC, HYDROSTATIC, THRUST
from pipeline.synth import tomlout
from pipeline.synth.artifacts import ArtifactLog, FrameOffset, apply_artifacts
from pipeline.synth.bags import ArrayStream, write_ros1_bag, write_ros2_bag
from pipeline.synth.config import SynthConfig, SynthError
from pipeline.synth.lab import Lab, hydrodynamic_scenario, hydrostatic_scenario, load_lab
from pipeline.synth.loadcell import (
    LoadCellRig,
    cell_counts,
    loadcell_csv,
    plateau_index,
    staircase,
    staircase_levels,
)
from pipeline.synth.truth import (
    VehicleTruth,
    body_track,
    draw_vehicle_truth,
    oscillation_period,
    resample_track,
    signed,
    stream,
    with_rod,
)

if TYPE_CHECKING:
    import pandas as pd

BODIES = ("A", "B")
PWM_TOPIC = "/thrusters/pwm"
HOLDOUT_PWM_US = 1600.0  #: the level the up-down thrust run holds out of its fit
HYDROSTATIC_EQUILIBRIUM_DEG = -45.0  # A's roll at rest with B rolled +90 deg (equal spheres)


def topic(body: str) -> str:
    """The Qualisys driver's topic of a rigid body."""
    return f"/qualisys/{body}/pose"


@dataclass(frozen=True)
class GeneratedCampaign:
    """What :func:`generate_campaign` wrote.

    Attributes:
        path: the campaign folder.
        seed: the seed.
        files: the campaign's files, relative to ``path``, sorted.
        size_bytes: their total size.
        truth: the truth document (the content of truth.toml).
    """

    path: Path
    seed: int
    files: tuple[str, ...]
    size_bytes: int
    truth: dict[str, Any] = field(repr=False)


def generate_campaign(path: str | Path, seed: int, *, config: SynthConfig | None = None,
                      force: bool = False) -> GeneratedCampaign:
    """Generate the synthetic demo campaign into ``path``.

    Args:
        path: the campaign folder to create (e.g. ``raw/demo``).
        seed: the random seed; the same seed and config give byte-identical files.
        config: sizes and artifact levels (default: the full lab week;
            ``SynthConfig.small()`` for tests).
        force: replace an existing non-empty folder.

    Raises:
        SynthError: ``path`` exists and is not empty (without ``force``) or is a file.
    """
    config = config or SynthConfig()
    target = Path(path)
    if target.exists() and not target.is_dir():
        raise SynthError(target, "exists and is not a folder; choose another campaign folder")
    if target.is_dir() and any(target.iterdir()) and not force:
        raise SynthError(target, "folder exists and is not empty; remove it or pass --force")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise SynthError(target, f"seed must be a non-negative integer, got {seed!r}")
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.synth-", dir=target.parent))
    try:
        truth = _build(tmp, target.name, seed, config)
        files = tuple(sorted(str(p.relative_to(tmp)) for p in tmp.rglob("*") if p.is_file()))
        size = sum((tmp / f).stat().st_size for f in files)
        os.chmod(tmp, 0o755)
        _swap_into_place(tmp, target)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return GeneratedCampaign(target, seed, files, size, truth)


def _swap_into_place(tmp: Path, target: Path) -> None:
    """Rename the finished folder onto ``target`` (an old one is moved aside, then removed)."""
    old = None
    if target.exists():
        if not any(target.iterdir()):
            target.rmdir()
        else:
            old = Path(tempfile.mkdtemp(prefix=f".{target.name}.old-", dir=target.parent))
            os.replace(target, old / target.name)
    os.replace(tmp, target)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


# ----------------------------------------------------------------------------- building


def _epoch_ns(iso: str) -> int:
    t = dt.datetime.fromisoformat(iso)
    if t.tzinfo is None:
        t = t.replace(tzinfo=dt.UTC)
    return round(t.timestamp()) * 1_000_000_000


def _iso(ns: int) -> str:
    return dt.datetime.fromtimestamp(ns / 1e9, dt.UTC).isoformat(timespec="milliseconds")


def _toml(doc: dict[str, Any], comment: str) -> str:
    lines = "".join(f"# {line}\n".replace("# \n", "#\n") for line in comment.splitlines())
    return lines + "\n" + tomlout.dumps(doc)


def _write(root: Path, rel: str, text: str) -> None:
    p = root / rel
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(text, encoding="utf-8", newline="\n")


def _du(p: Path) -> int:
    """Size of a file, or of every file below a folder, bytes."""
    return sum(f.stat().st_size for f in p.rglob("*") if f.is_file()) if p.is_dir() \
        else p.stat().st_size


def _r(x: float, nd: int = 6) -> float:
    return float(round(float(x), nd))


def _three(values: Iterable[float]) -> tuple[float, float, float]:
    """The three values (x, y, z or one per load cell) as a tuple of three."""
    a, b, c = values
    return (a, b, c)


def _vec(v: Any, nd: int = 6) -> list[float]:
    return [_r(x, nd) for x in np.asarray(v, dtype=float).ravel()]


def _rpy_deg(quat: np.ndarray) -> np.ndarray:
    result: np.ndarray = np.degrees(np.asarray(rpy_from_quat(quat), dtype=float))
    return result


def _mocap_times(duration: float, rate: float) -> np.ndarray:
    return np.arange(round(duration * rate)) / rate


def _artifact_doc(log: ArtifactLog, rate: float) -> dict[str, Any]:
    return {
        "marker_noise_m": log.noise_m,
        "marker_noise_deg": log.noise_deg,
        "latency_s": list(log.latency_s),
        "missing_samples": log.count("missing"),
        "nan_samples": log.count("nan"),
        "frozen_samples": log.count("frozen"),
        "intervals": [
            {"body": i.body, "kind": i.kind, "start_sample": i.start, "samples": i.samples,
             "t_start_s": i.t_start, "t_end_s": _r(i.t_start + i.samples / rate)}
            for i in log.intervals
        ],
    }


def _build(root: Path, name: str, seed: int, config: SynthConfig) -> dict[str, Any]:
    lab = load_lab()
    start_ns = _epoch_ns(config.start_utc)
    # --- the lab's model files
    for vehicle in lab.vehicles:
        _write(root, f"vehicles/{vehicle}.toml", _toml(
            lab.module_document(vehicle),
            f"Module parameters of the '{vehicle}' vehicle (model format, docs/formats.md).\n"
            "The lab's nominal model; the synthetic truth differs from it (truth.toml)."))
    hs_doc = hydrostatic_scenario(lab, config.hydrostatic_duration_s)
    _write(root, "scenarios/hydrostatic.toml", _toml(
        hs_doc, "Scenario of the hydrostatic free-decay runs (model format)."))
    hd_runs = {"hydrodynamic_identical": "standard", "hydrodynamic_small": "small"}
    hd_rng = {run: stream(seed, f"run/{run}") for run in hd_runs}
    hd_rest = {run: _on_grid(rng.uniform(*config.rest_s), config.sim_rate_hz)
               for run, rng in hd_rng.items()}
    for run, vb in hd_runs.items():
        step_off = _on_grid(hd_rest[run] + config.step_length_s, config.sim_rate_hz)
        doc = hydrodynamic_scenario(lab, vb, config.hydrodynamic_duration_s, hd_rest[run],
                                    step_off, config.step_pwm)
        _write(root, f"scenarios/{run}.toml", _toml(
            doc, f"Scenario of the {run} run (model format); the run simulation replaces the "
                 "inputs by the recorded PWM."))

    truths = {
        v: draw_vehicle_truth(seed, v, lab.has_thruster(v), config, lab.thruster["K_L"],
                              lab.thruster["K_Q"])
        for v in lab.vehicles
    }
    truth: dict[str, Any] = {
        "synthetic": True,
        "seed": seed,
        "generator": "pipeline.synth.generate_campaign",
        "start_utc": config.start_utc,
        "config": {k: list(v) if isinstance(v, tuple) else v
                   for k, v in dataclasses.asdict(config).items()},
        "rod": {"length_m": lab.rod.length, "mass_kg": lab.rod.mass,
                "weight_n": _r(lab.rod.weight), "buoyancy_n": _r(lab.rod.buoyancy),
                "extra_buoyancy_per_module_n": _r(0.5 * lab.rod.net_weight),
                "diameter_m": lab.rod.diameter, "exposed_length_m": lab.rod.exposed_length,
                "drag_coefficient": lab.rod.drag_coefficient,
                "note": "a third module rigidly joined between A and B in every truth "
                        "simulation; massless and absent in the model"},
        "vehicles": {v: _vehicle_truth_doc(t) for v, t in truths.items()},
        "runs": {},
    }
    runs_manifest: list[tuple[str, dict[str, Any]]] = []
    clock = start_ns
    # --- hydrostatic free decay (ROS1)
    nominal_hs = model.load_scenario(root / "scenarios/hydrostatic.toml")
    first_sign = stream(seed, "hydrostatic/signs").choice([-1.0, 1.0])
    for i in range(1, config.hydrostatic_runs + 1):
        run = f"hydrostatic_{i}"
        doc, info = _hydrostatic_run(root, run, i, seed, config, lab, nominal_hs, truths,
                                     clock, float(first_sign * (-1) ** (i - 1)))
        doc["size_bytes"] = _du(root / doc["file"])
        truth["runs"][run] = doc
        runs_manifest.append((run, info))
        clock += 600 * 1_000_000_000
    # --- hydrodynamic steps (ROS2)
    for (run, vb), storage in zip(hd_runs.items(), ("mcap", "sqlite3"), strict=True):
        nominal = model.load_scenario(root / f"scenarios/{run}.toml")
        doc, info = _hydrodynamic_run(root, run, vb, storage, hd_rng[run], hd_rest[run], config,
                                      lab, nominal, truths, clock)
        doc["size_bytes"] = _du(root / doc["file"])
        truth["runs"][run] = doc
        runs_manifest.append((run, info))
        clock += 900 * 1_000_000_000
    # --- thruster tests (load-cell CSV)
    rig_doc, logs = _thrust_logs(root, seed, config, truths, clock)
    truth["loadcell_rig"] = rig_doc
    for run, (doc, info) in logs.items():
        doc["size_bytes"] = _du(root / doc["file"])
        truth["runs"][run] = doc
        runs_manifest.append((run, info))

    _write(root, "truth.toml", _toml(
        truth, "TRUTH of the synthetic campaign: every parameter and injected artifact.\n"
               "Only the identification page reads it (the manifest's truth key), beside the\n"
               "estimates; no computation does. Angles in degrees where named _deg."))
    _write(root, "campaign.toml", _manifest(name, seed, config, lab, rig_doc, runs_manifest))
    _write(root, "README.md", _readme(name, seed, config, truth))
    return truth


def _vehicle_truth_doc(t: VehicleTruth) -> dict[str, Any]:
    doc: dict[str, Any] = {"linear_damping_factor": list(t.linear_factor),
                           "quadratic_damping_factor": list(t.quadratic_factor)}
    if t.thrust is not None:
        doc["thrust_curve"] = {"K_L": t.thrust.K_L, "K_Q": t.thrust.K_Q,
                               "K_L_reverse": t.thrust.K_L_reverse,
                               "K_Q_reverse": t.thrust.K_Q_reverse,
                               "neutral": t.thrust.neutral,
                               "model": "f = K_L n + K_Q |n| n, n = PWM - neutral; "
                                        "the _reverse coefficients for n < 0"}
    return doc


def _simulate(truth_scenario: model.Scenario, duration: float, config: SynthConfig
              ) -> pd.DataFrame:
    """The truth simulation at ``sim_rate_hz`` with the truth's tolerances (DOP853)."""
    solver = dataclasses.replace(truth_scenario.solver, method="DOP853", rtol=config.sim_rtol,
                                 atol=config.sim_atol)
    scenario = dataclasses.replace(truth_scenario, solver=solver)
    return model.simulate(scenario, duration=duration, rate=config.sim_rate_hz)


def _on_grid(t: float, rate: float) -> float:
    """``t`` rounded to the simulation's output grid (so input steps fall on a sample)."""
    return _r(round(t * rate) / rate, 6)


def _hydrostatic_run(root: Path, run: str, index: int, seed: int, config: SynthConfig, lab: Lab,
                     nominal: model.Scenario, truths: dict[str, VehicleTruth], start_ns: int,
                     sign: float) -> tuple[dict[str, Any], dict[str, Any]]:
    rng = stream(seed, f"run/{run}")
    hold = _r(rng.uniform(*config.hold_s), 3)
    offset = _r(sign * rng.uniform(*config.release_offset_deg), 3)
    yaw = _r(rng.uniform(-15.0, 15.0), 3)
    position = [_r(rng.uniform(9.0, 12.0), 3), _r(rng.uniform(2.5, 3.5), 3),
                _r(rng.uniform(0.9, 1.3), 3)]
    roll = HYDROSTATIC_EQUILIBRIUM_DEG + offset
    q0 = np.asarray(quat_from_rpy(*np.radians([roll, 0.0, yaw])))
    duration = config.hydrostatic_duration_s
    initial = {"A": model.InitialState(np.asarray(position), q0, np.zeros(6))}
    sphere = truths["sphere"]
    scenario = with_rod(nominal, lab.rod, {"A": sphere, "B": sphere}, initial=initial)
    table = _simulate(scenario, duration - hold + 2.0 / config.sim_rate_hz, config)
    t = _mocap_times(duration, config.mocap_rate_hz)
    held = t < hold
    tracks = {}
    for body in BODIES:
        ts, pos, quat = body_track(table, body)
        p, q = resample_track(ts, pos, quat, t[~held] - hold)
        tracks[body] = (np.vstack([np.repeat(pos[:1], held.sum(), 0), p]),
                        np.vstack([np.repeat(quat[:1], held.sum(), 0), q]))
    roll_a = _rpy_deg(tracks["A"][1])[:, 0]
    after = ~held
    eq_tail = float(np.mean(roll_a[t > t[-1] - 5.0]))
    period = oscillation_period(t[after], roll_a[after], HYDROSTATIC_EQUILIBRIUM_DEG)
    streams, log = apply_artifacts(t, start_ns, tracks, {b: topic(b) for b in BODIES}, config,
                                   stream(seed, f"artifacts/{run}"), protected=(hold,))
    write_ros1_bag(root / f"{run}.bag", streams)
    _, _, qb = body_track(table, "B")
    doc = {
        "kind": HYDROSTATIC,
        "file": f"{run}.bag",
        "start_utc": _iso(start_ns),
        "duration_s": duration,
        "release_time_s": hold,
        "release_roll_deg": {"A": _r(roll, 4), "B": _r(_rpy_deg(qb[0])[0], 4)},
        "release_offset_deg": offset,
        "release_yaw_deg": yaw,
        "release_position_m": position,
        "equilibrium_roll_deg": {"A": HYDROSTATIC_EQUILIBRIUM_DEG,
                                 "B": HYDROSTATIC_EQUILIBRIUM_DEG + 90.0},
        "final_roll_deg": {"A": _r(eq_tail, 4)},
        "period_s": _r(period, 4),
        "frame_offset": {"rpy_deg": [0.0, 0.0, 0.0], "translation_m": [0.0, 0.0, 0.0]},
        "artifacts": _artifact_doc(log, config.mocap_rate_hz),
    }
    info = {"kind": HYDROSTATIC, "files": [f"{run}.bag"],
            "scenario": "scenarios/hydrostatic.toml",
            "notes": f"free decay {index} of {config.hydrostatic_runs}: held still, then "
                     "released by hand; ROS1 bag from the Qualisys driver (lz4 chunks)"}
    return doc, info


def _hydrodynamic_run(root: Path, run: str, vehicle_b: str, storage: str,
                      rng: np.random.Generator, rest: float, config: SynthConfig, lab: Lab,
                      nominal: model.Scenario, truths: dict[str, VehicleTruth],
                      start_ns: int) -> tuple[dict[str, Any], dict[str, Any]]:
    duration = config.hydrodynamic_duration_s
    step_on = rest
    step_off = _on_grid(rest + config.step_length_s, config.sim_rate_hz)
    misalignment = {
        f"{m}.T1": (_r(signed(rng, config.misalignment_deg), 3),
                    _r(signed(rng, config.misalignment_deg), 3))
        for m in BODIES
    }
    offset = FrameOffset(
        rpy_deg=(_r(signed(rng, config.frame_tilt_deg), 3),
                 _r(signed(rng, config.frame_tilt_deg), 3),
                 _r(signed(rng, config.frame_yaw_deg), 3)),
        translation_m=_three(_r(signed(rng, config.frame_shift_m), 4) for _ in range(3)),
    )
    yaw = _r(rng.uniform(-10.0, 10.0), 3)
    position = [_r(rng.uniform(3.0, 6.0), 3), _r(rng.uniform(2.0, 3.0), 3),
                _r(rng.uniform(0.9, 1.2), 3)]
    q0 = np.asarray(quat_from_rpy(0.0, 0.0, math.radians(yaw)))
    steps = [(0.0, 1500.0), (step_on, config.step_pwm), (step_off, 1500.0)]
    inputs = {f"{m}.T1": model.InputSignal.steps("pwm", steps) for m in BODIES}
    initial = {"A": model.InitialState(np.asarray(position), q0, np.zeros(6))}
    scenario = with_rod(nominal, lab.rod, {"A": truths["standard"], "B": truths[vehicle_b]},
                        misalignment, initial=initial, inputs=inputs)
    table = _simulate(scenario, duration + 2.0 / config.sim_rate_hz, config)
    t = _mocap_times(duration, config.mocap_rate_hz)
    tracks, ned = {}, {}
    for body in BODIES:
        ts, pos, quat = body_track(table, body)
        p, q = resample_track(ts, pos, quat, t, breaks=(step_on, step_off))
        ned[body] = (p, q)
        tracks[body] = offset.apply(p, q)
    streams, log = apply_artifacts(t, start_ns, tracks, {b: topic(b) for b in BODIES}, config,
                                   rng, protected=(step_on, step_off))
    pwm_t = rng.uniform(0.0, 1.0 / config.pwm_rate_hz) + np.arange(
        math.floor((duration - 0.02) * config.pwm_rate_hz)) / config.pwm_rate_hz
    step_t = np.array([s[0] for s in steps])
    cmd = np.array([s[1] for s in steps])[np.searchsorted(step_t, pwm_t, side="right") - 1]
    pwm = ArrayStream(PWM_TOPIC, start_ns + np.rint(pwm_t * 1e9).astype(np.int64),
                      np.column_stack([cmd, cmd]))
    write_ros2_bag(root / run, streams, [pwm], storage=storage)
    # yaw drift of the assembly (toward port = negative yaw) and speed, in NED
    yaw_a = _rpy_deg(ned["A"][1])[:, 2]
    centre = 0.5 * (ned["A"][0] + ned["B"][0])
    speed = np.linalg.norm(np.diff(centre, axis=0), axis=1) * config.mocap_rate_hz
    on = (t[1:] > step_on) & (t[1:] <= step_off)
    doc = {
        "kind": HYDRODYNAMIC,
        "file": run,
        "storage": storage,
        "start_utc": _iso(start_ns),
        "duration_s": duration,
        "vehicles": {"A": "standard", "B": vehicle_b},
        "initial_position_m": position,
        "initial_yaw_deg": yaw,
        "pwm": {"topic": PWM_TOPIC, "channels": ["A.T1", "B.T1"], "rate_hz": config.pwm_rate_hz,
                "steps": [[s[0], s[1]] for s in steps],
                "first_sample_s": _r(pwm_t[0], 6)},
        "onset_time_s": step_on,
        "step_off_time_s": step_off,
        "thruster_misalignment_deg": {k: {"yaw": v[0], "pitch": v[1]}
                                      for k, v in misalignment.items()},
        "frame_offset": {
            "rpy_deg": list(offset.rpy_deg), "translation_m": list(offset.translation_m),
            "quaternion": _vec(offset.quaternion, 9),
            "convention": "p_mocap = R(q) p_ned + translation; q_mocap = q (x) q_ned",
        },
        "max_speed_m_s": _r(float(speed[on].max()) if on.any() else 0.0, 4),
        "yaw_change_deg": _r(float(np.degrees(np.unwrap(np.radians(yaw_a)))[-1] - yaw_a[0]), 4),
        "artifacts": _artifact_doc(log, config.mocap_rate_hz),
    }
    info = {"kind": HYDRODYNAMIC, "files": [run], "scenario": f"scenarios/{run}.toml",
            "pwm_topic": PWM_TOPIC, "pwm_channels": ["A.T1", "B.T1"],
            "thrust_fits": {"A.T1": "thrust_standard",
                            "B.T1": "thrust_standard" if vehicle_b == "standard"
                            else "thrust_small"},
            "notes": f"step on both thrusters (A standard, B {vehicle_b}); ROS2 bag "
                     f"({storage}); the tracking frame was initialised off NED"}
    return doc, info


def _thrust_logs(root: Path, seed: int, config: SynthConfig, truths: dict[str, VehicleTruth],
                 start_ns: int) -> tuple[dict[str, Any], dict[str, tuple[dict, dict]]]:
    rng = stream(seed, "loadcell/rig")
    raw_shares = rng.uniform(0.8, 1.2, 3)
    shares = tuple(_r(s, 4) for s in raw_shares / raw_shares.sum())
    shares = (shares[0], shares[1], _r(1.0 - shares[0] - shares[1], 4))
    zero = _three(float(z) for z in rng.integers(8, 40, 3))
    scale = config.loadcell_scale_n
    rig_doc = {
        "cells": 3, "rating_kg": config.loadcell_rating_kg, "bits": config.loadcell_bits,
        "scale_n_per_count": scale, "shares": list(shares), "zero_counts": list(zero),
        "noise_counts": config.loadcell_noise_counts,
        "noise_relative": config.loadcell_noise_rel, "thrust_lag_s": config.thrust_lag_s,
        "plateau_spread": config.plateau_spread,
        "sample_rate_hz": config.loadcell_rate_hz, "tare_segment_s": config.thrust_tare_s,
        "note": "counts = round(zero + (tare + share * thrust + noise) / scale), clipped to "
                "the ADC range; the manifest gives scale and zero (offset), the tare is unknown",
    }
    up = staircase_levels(1500.0, config.thrust_max_pwm, config.thrust_step_us)
    updown = (up + staircase_levels(config.thrust_max_pwm, config.thrust_min_pwm,
                                    config.thrust_step_us)[1:]
              + staircase_levels(config.thrust_min_pwm, 1500.0, config.thrust_step_us)[1:])
    logs = {"thrust_standard": ("standard", up), "thrust_small": ("small", up),
            "thrust_standard_updown": ("standard", updown)}
    out = {}
    for run, (vehicle, levels) in logs.items():
        lrng = stream(seed, f"loadcell/{run}")
        tare = _three(_r(v, 4) for v in lrng.uniform(10.0, 30.0, 3))
        rig = LoadCellRig(scale, shares, zero, tare, config.loadcell_noise_counts,
                          config.loadcell_noise_rel, config.thrust_lag_s, config.loadcell_rate_hz)
        curve = truths[vehicle].thrust
        assert curve is not None
        t, pwm = staircase(levels, config.thrust_tare_s, config.thrust_dwell_s, rig.rate_hz)
        # segment 0 is the tare, 1.. the levels (a first level of 1500 merges with the tare)
        n_seg = int(plateau_index(pwm)[-1]) + 1
        factor = np.round(1.0 + config.plateau_spread * lrng.standard_normal(n_seg), 5)
        _, counts = cell_counts(pwm, curve, rig, lrng, factor)
        seg = plateau_index(pwm)
        level_factor = [float(factor[seg[round((config.thrust_tare_s + (k + 0.5)
                                                * config.thrust_dwell_s) * rig.rate_hz)]])
                        for k in range(len(levels))]
        counts = np.clip(counts, 0, 2**config.loadcell_bits - 1)
        _write(root, f"{run}.csv", loadcell_csv(t, pwm, counts))
        plateau = curve.thrust(np.asarray(levels))
        doc = {
            "kind": THRUST, "file": f"{run}.csv", "vehicle": vehicle,
            "start_utc": _iso(start_ns), "samples": int(t.size),
            "duration_s": _r(t.size / rig.rate_hz, 3),
            "tare_n": list(tare),
            "tare_counts": [_r(v / scale, 3) for v in tare],
            "levels_us": levels,
            "true_thrust_n": [_r(v, 5) for v in plateau],
            "plateau_factor": level_factor,
            "plateau_thrust_n": [_r(v * k, 5) for v, k in zip(plateau, level_factor,
                                                               strict=True)],
            "reverse": bool(min(levels) < 1500.0),
            "clipped_samples": int(np.sum((counts == 0) | (counts == 2**config.loadcell_bits - 1))),
        }
        info: dict[str, Any] = {"kind": THRUST, "vehicle": vehicle, "files": [f"{run}.csv"],
                "notes": ("up-down staircase through reverse: " if doc["reverse"] else
                          "forward staircase: ")
                + f"{len(levels)} PWM levels held {config.thrust_dwell_s:g} s after "
                  f"{config.thrust_tare_s:g} s of no thrust for taring"}
        if doc["reverse"] and HOLDOUT_PWM_US in levels:
            # one level left out and predicted, so that the page shows the curve and its
            # prediction band tested on plateaus they were not fitted to
            info["fit"] = {"holdout_pwm_us": HOLDOUT_PWM_US}
        out[run] = (doc, info)
        start_ns += 1800 * 1_000_000_000
    return rig_doc, out


# ------------------------------------------------------------------------- text outputs


_tv = tomlout.value


def _manifest(name: str, seed: int, config: SynthConfig, lab: Lab, rig: dict[str, Any],
              runs: list[tuple[str, dict[str, Any]]]) -> str:
    scale = rig["scale_n_per_count"]
    description = (f"Synthetic lab week after the paper (seed {seed}): "
                   f"{config.hydrostatic_runs} free-decay runs, two thruster-step runs, "
                   "three thruster tests")
    lines = [
        "# Campaign manifest (docs/formats.md). SYNTHETIC: generated by",
        f"# `reconflab synth` with seed {seed}; the truth behind it is in truth.toml.",
        "",
        "# shown beside the identified estimates on the identification page; no computation",
        "# reads it",
        'truth = "truth.toml"',
        "",
        "[campaign]",
        f"name = {_tv(name)}",
        f"description = {_tv(description)}",
        "synthetic = true",
        "",
    ]
    for v in lab.vehicles:
        lines += [f"[vehicles.{v}]", f"params = {_tv('vehicles/' + v + '.toml')}",
                  f"description = {_tv(lab.description(v))}", ""]
    lines += [
        "[filter]",
        "order = 6",
        "mocap_cutoff_hz = 5.0",
        "loadcell_cutoff_hz = 2.0",
        "mean_window_s = 2.5  # s: the paper's 500 samples at 200 Hz",
        "mocap_mean_window = 1",
        "max_gap_s = 0.2",
        "",
        "[loadcell]",
        'cells = ["cell_1", "cell_2", "cell_3"]',
        'units = "counts"',
        f"scale = {_tv([scale] * 3)}",
        f"offset = {_tv(rig['zero_counts'])}",
        f"sample_rate_hz = {_tv(float(config.loadcell_rate_hz))}",
        'time_column = "t"',
        'pwm_column = "pwm"',
        f"rating_kg = {_tv(float(config.loadcell_rating_kg))}",
        f"resolution_n = {_tv(scale)}",
        "neutral_pwm_us = 1500.0",
        f"tare_s = {_tv(float(config.thrust_tare_s))}",
        "",
    ]
    for run, info in runs:
        lines += [f"[runs.{run}]", f"kind = {_tv(info['kind'])}"]
        if info["kind"] == THRUST:
            lines.append(f"vehicle = {_tv(info['vehicle'])}")
        lines.append(f"files = {_tv(info['files'])}")
        if info["kind"] != THRUST:
            lines += [f"scenario = {_tv(info['scenario'])}",
                      f"bodies = {_tv({b: topic(b) for b in BODIES})}",
                      'time_source = "header"']
        if info["kind"] == HYDRODYNAMIC:
            lines += [f"pwm_topic = {_tv(info['pwm_topic'])}",
                      f"pwm_channels = {_tv(info['pwm_channels'])}",
                      f"thrust_fits = {_tv(info['thrust_fits'])}"]
        lines += [f"notes = {_tv(info['notes'])}", ""]
        if info.get("fit"):
            lines += [f"[runs.{run}.fit]",
                      *(f"{k} = {_tv(v)}" for k, v in info["fit"].items()), ""]
    lines += _identify_table([r for r, _ in runs])
    lines += DEMO_UNCERTAINTY
    return "\n".join(lines)


# uncertainty: the demo's [uncertainty] table (pipeline/core/settings_uncertainty.py), a
# sample size that costs seconds; its intervals are wide at this size
DEMO_UNCERTAINTY = [
    "[uncertainty]",
    "samples = 16",
    "seed = 1",
    "chunk = 32",
    "bootstrap = 100",
    "",
    "[uncertainty.parameters]",
    '"sphere.linear_damping.K_p" = { dist = "uniform", rel = 0.3 }',
    '"sphere.quadratic_damping.K_pp" = { dist = "uniform", rel = 0.3 }',
    '"sphere.r_b.z" = { dist = "normal", sd = 0.001 }',
    '"standard.linear_damping.N_r" = { dist = "uniform", rel = 0.3 }',
    '"standard.thrusters.T1" = "fit"',
    '"small.thrusters.T1" = "fit"',
    '"standard.thrusters.T1.yaw_deg" = { dist = "normal", sd = 1.0 }',
    "",
]


def _identify_table(runs: list[str]) -> list[str]:
    """The demo's [identify] table: the last two free decays held out for validation."""
    decays = [r for r in runs if r.startswith("hydrostatic_")]
    steps = [r for r in runs if r.startswith("hydrodynamic_")]
    if len(decays) < 3:  # too few decays to hold two out: the default split
        return []
    return ["# --- identify: the fit of the module parameters (docs/identify.md); the last",
            "# two free decays are held out to test the identified model.",
            "[identify]",
            f"training = {_tv(decays[:-2] + steps)}",
            f"validation = {_tv(decays[-2:])}",
            ""]


def _size(n: int) -> str:
    return f"{n / 1e6:.2f} MB" if n >= 1e5 else f"{n / 1e3:.1f} kB"


def _readme(name: str, seed: int, config: SynthConfig, truth: dict[str, Any]) -> str:
    runs = truth["runs"]
    rod = truth["rod"]
    v = truth["vehicles"]
    rig = truth["loadcell_rig"]
    out = [
        f"# Campaign `{name}`: SYNTHETIC data",
        "",
        "**This campaign is synthetic.** No water was splashed: every file was generated by "
        f"`reconflab synth` (seed {seed}) from the project's own model plus deliberate "
        "differences and recording artifacts, so that the pipeline has data whose truth is "
        "known. Generating again with the same seed (into a folder of the same name) gives "
        "byte-identical files. The truth "
        "(every parameter and injected artifact) is in `truth.toml`; no computation of the "
        "pipeline reads it: the manifest's `truth` key shows it beside the identified "
        "estimates on the identification page.",
        "",
        "## Files",
        "",
        "| run | kind | file | size | content |",
        "|---|---|---|---|---|",
    ]
    for run, d in runs.items():
        if d["kind"] == HYDROSTATIC:
            what = (f"ROS1 bag, /qualisys/A/pose and /qualisys/B/pose (PoseStamped, "
                    f"{config.mocap_rate_hz:g} Hz), {d['duration_s']:g} s, released at "
                    f"{d['release_time_s']:g} s from A roll {d['release_roll_deg']['A']:.1f} deg")
        elif d["kind"] == HYDRODYNAMIC:
            what = (f"ROS2 bag folder ({d['storage']}), poses at {config.mocap_rate_hz:g} Hz "
                    f"and {PWM_TOPIC} (Float32MultiArray [A.T1, B.T1], us, "
                    f"{config.pwm_rate_hz:g} Hz); step to {config.step_pwm:g} us at "
                    f"{d['onset_time_s']:g} s, back at {d['step_off_time_s']:g} s")
        else:
            what = (f"load-cell CSV t, pwm, cell_1..3 (raw counts, {config.loadcell_rate_hz:g} "
                    f"Hz), {len(d['levels_us'])} PWM levels {min(d['levels_us']):g}-"
                    f"{max(d['levels_us']):g} us"
                    + (" up and down through reverse" if d["reverse"] else ""))
        out.append(f"| {run} | {d['kind']} | `{d['file']}` | {_size(d['size_bytes'])} | {what} |")
    out += [
        "",
        "The model the pipeline simulates with is `vehicles/*.toml` (sphere: paper Table I; "
        "standard: Table III with one T200 on the Table IV curve; small: Table III scaled to "
        "a 0.14 m sphere) and `scenarios/*.toml`.",
        "",
        "## How the truth differs from the model",
        "",
        f"- **Rod**: {rod['mass_kg']:g} kg, {rod['length_m'] * 1000:g} mm, "
        f"{rod['diameter_m'] * 1000:g} mm steel; simulated as a third module between A and "
        f"B with weight {rod['weight_n']:.3f} N, buoyancy {rod['buoyancy_n']:.3f} N, cross-flow "
        f"drag (C_d {rod['drag_coefficient']:g} over {rod['exposed_length_m']:g} m) and added "
        f"mass. Each module carries {rod['extra_buoyancy_per_module_n']:.3f} N of extra "
        "buoyancy (trimmed neutral). The model's rod is massless and dragless.",
        "- **Damping** (truth / model, per DOF u v w p q r):",
    ]
    for name_v, dv in v.items():
        lin = ", ".join(f"{x:.2f}" for x in dv["linear_damping_factor"])
        quad = ", ".join(f"{x:.2f}" for x in dv["quadratic_damping_factor"])
        out.append(f"  - {name_v}: linear x[{lin}], quadratic x[{quad}]")
    out.append("- **Thrust curves** (f = K_L n + K_Q |n| n; Table IV: K_L 3.123e-2 N/us, "
               "K_Q 2.52e-4 N/us^2):")
    for name_v, dv in v.items():
        if "thrust_curve" in dv:
            c = dv["thrust_curve"]
            out.append(f"  - {name_v}: K_L {c['K_L']:.5g}, K_Q {c['K_Q']:.5g}; reverse (n < 0) "
                       f"K_L {c['K_L_reverse']:.5g}, K_Q {c['K_Q_reverse']:.5g}")
    out.append("- **Thruster misalignment** (yaw, pitch in deg, hydrodynamic runs):")
    for run, d in runs.items():
        if d["kind"] == HYDRODYNAMIC:
            mis = "; ".join(f"{k} {m['yaw']:+.2f}, {m['pitch']:+.2f}"
                            for k, m in d["thruster_misalignment_deg"].items())
            out.append(f"  - {run}: {mis}")
    out.append("- **Tracking-frame offset** (hydrodynamic runs only; the hydrostatic runs are "
               "in NED): p_mocap = R p_ned + t, q_mocap = q_off (x) q_ned:")
    for run, d in runs.items():
        if d["kind"] == HYDRODYNAMIC:
            f = d["frame_offset"]
            out.append(f"  - {run}: roll/pitch/yaw {', '.join(f'{x:+.2f}' for x in f['rpy_deg'])}"
                       f" deg, translation {', '.join(f'{x:+.3f}' for x in f['translation_m'])} m")
    out += [
        "",
        "## Recording artifacts",
        "",
        f"- **Marker noise**: {config.marker_noise_m * 1000:g} mm per axis and "
        f"{config.marker_noise_deg:g} deg per axis (1 sigma, white).",
        "- **Dropouts** (lost tracking): either no message at all for some samples, or "
        "messages whose pose is NaN.",
        "- **Frozen repeats**: the driver republishes the last pose unchanged (with new "
        "stamps) for some samples.",
        f"- **Record-time latency**: {config.latency_s[0] * 1000:g}-"
        f"{config.latency_s[1] * 1000:g} ms after the header stamp; the header stamp is the "
        "capture time.",
        "- **Quaternion hemisphere**: the driver writes w >= 0, so the sign may flip.",
        "",
        "| run | missing samples | NaN samples | frozen samples |",
        "|---|---|---|---|",
    ]
    for run, d in runs.items():
        if "artifacts" in d:
            a = d["artifacts"]
            out.append(f"| {run} | {a['missing_samples']} | {a['nan_samples']} | "
                       f"{a['frozen_samples']} |")
    out += [
        "",
        f"- **Load cells**: 3 cells sharing the thrust "
        f"({', '.join(f'{s:.3f}' for s in rig['shares'])}), "
        f"{rig['rating_kg']:g} kg rating on a {rig['bits']}-bit ADC, so one count is "
        f"{rig['scale_n_per_count']:.5f} N; white noise {rig['noise_counts']:g} counts plus "
        f"{rig['noise_relative'] * 100:g} % of each cell's share of the thrust (1 sigma); the "
        f"thrust follows a PWM step with a {rig['thrust_lag_s']:g} s lag and varies by "
        f"{rig['plateau_spread'] * 100:g} % (1 sigma) from one plateau to the next around the "
        "true curve (the tank's recirculation, the battery); each log starts with "
        f"{rig['tare_segment_s']:g} s of no thrust. Tare offsets (unknown to the pipeline):",
    ]
    for run, d in runs.items():
        if d["kind"] == THRUST:
            out.append(f"  - {run}: {', '.join(f'{x:.2f}' for x in d['tare_n'])} N "
                       f"({', '.join(f'{x:.0f}' for x in d['tare_counts'])} counts)")
    out += ["", "## Free-decay runs", "",
            "| run | release (s) | A roll at release (deg) | offset from equilibrium (deg) "
            "| period (s) |", "|---|---|---|---|---|"]
    for run, d in runs.items():
        if d["kind"] == HYDROSTATIC:
            out.append(f"| {run} | {d['release_time_s']:.3f} | {d['release_roll_deg']['A']:.2f} "
                       f"| {d['release_offset_deg']:+.2f} | {d['period_s']:.3f} |")
    out += ["", "## Hydrodynamic runs", "",
            "| run | B | step on (s) | step off (s) | max speed (m/s) | yaw change (deg) |",
            "|---|---|---|---|---|---|"]
    for run, d in runs.items():
        if d["kind"] == HYDRODYNAMIC:
            out.append(f"| {run} | {d['vehicles']['B']} | {d['onset_time_s']:g} | "
                       f"{d['step_off_time_s']:g} | {d['max_speed_m_s']:.3f} | "
                       f"{d['yaw_change_deg']:+.1f} |")
    out += ["", "Yaw change in NED over the record (negative: toward port). With identical "
            "modules only the thruster misalignment and the rod turn the pair; the smaller "
            "module B makes it turn toward port.", ""]
    out += [f"A's equilibrium roll is {HYDROSTATIC_EQUILIBRIUM_DEG:g} deg (B's +45 deg): the "
            "restoring moments of the two modules balance when both are 45 deg off upright.",
            ""]
    return "\n".join(out)

