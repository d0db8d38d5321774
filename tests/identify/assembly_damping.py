"""The roll damping of a connected assembly, to judge an identified decay against the demo's
truth (tests/test_end_to_end.py, benchmarks/bench_identify.py --demo).

A free decay of the demo pair swings both modules about A's x axis, through a point between
them: each module's centre moves on a 0.3 m arc, so the pair's roll damping is the modules'
own rotational damping (K_p, K_pp) plus their translational damping at that lever arm
(about (Z_w + Y_v) r^2 / 2 per module for a sphere, and the rod's cross-flow drag in the
truth). A decay measures the sum; the single coefficient K_p that the fit moves absorbs the
rest. So what a decay can be held to is the assembly's damping moment

    tau(omega) = c_lin omega + c_quad |omega| omega

about that axis, evaluated with the model's own damping law ``(D_L + D_Q |nu|) nu`` per module
(diagonal, body frame) at a rigid rotation of rate omega, and its equivalent linear damping at
the decay's roll-rate amplitude v: ``c_lin + 8/(3 pi) c_quad v``.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from collections.abc import Mapping
from pathlib import Path

import numpy as np

import model
from model.parameters import scenario_with
from model.rotation import quat_from_rpy, rotation_matrix

EQUIVALENT = 8.0 / (3.0 * math.pi)


def poses(scenario: model.Scenario, rpy_a_deg: tuple[float, float, float]
          ) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Each module's position (m) and rotation matrix with A at ``rpy_a_deg`` (the joints
    place the others), from the model's own first sample."""
    init = scenario.initial["A"]
    q = np.asarray(quat_from_rpy(*np.radians(np.asarray(rpy_a_deg, dtype=float))), dtype=float)
    s = dataclasses.replace(scenario, initial={"A": dataclasses.replace(
        init, quaternion=q, velocity=np.zeros(6))}, inputs={}, duration=0.02)
    row = model.simulate(s).iloc[0]
    out = {}
    for m in s.modules:
        p = np.array([row[f"{m}.x"], row[f"{m}.y"], row[f"{m}.z"]])
        qm = np.array([row[f"{m}.qw"], row[f"{m}.qx"], row[f"{m}.qy"], row[f"{m}.qz"]])
        out[m] = (p, rotation_matrix(qm))
    return out


def damping_moment(scenario: model.Scenario, placed: Mapping[str, tuple], omega: float
                   ) -> float:
    """The damping moment (N m) about A's x axis through the midpoint of A and B when the
    assembly turns rigidly about that axis at ``omega`` (rad/s)."""
    e = placed["A"][1][:, 0]
    centre = 0.5 * (placed["A"][0] + placed["B"][0])
    tau = 0.0
    for m, params in scenario.modules.items():
        p, R = placed[m]
        lever = p - centre
        nu = np.concatenate([R.T @ np.cross(omega * e, lever), R.T @ (omega * e)])
        wrench = (np.asarray(params.linear_damping)
                  + np.asarray(params.quadratic_damping) * np.abs(nu)) * nu
        tau += float(e @ (np.cross(lever, R @ wrench[:3]) + R @ wrench[3:]))
    return tau


def roll_damping(scenario: model.Scenario, rpy_a_deg: tuple[float, float, float]
                 ) -> tuple[float, float]:
    """(c_lin N m s/rad, c_quad N m s^2/rad^2) of the assembly (module docstring)."""
    placed = poses(scenario, rpy_a_deg)
    eps = 1e-6
    c_lin = damping_moment(scenario, placed, eps) / eps
    c_quad = damping_moment(scenario, placed, 1.0) - c_lin
    return c_lin, c_quad


def equivalent(c: tuple[float, float], amplitude: float) -> float:
    """The equivalent linear damping at roll-rate amplitude ``amplitude`` (rad/s)."""
    return c[0] + EQUIVALENT * c[1] * amplitude


def truth_scenario(nominal: model.Scenario, truth_toml: Path) -> model.Scenario:
    """The demo's truth of a free decay (the rod as a third module, damping factors of
    truth.toml), built as the generator built it."""
    from pipeline.synth.truth import Rod, VehicleTruth, with_rod

    truth = tomllib.loads(Path(truth_toml).read_text())
    r = truth["rod"]
    rod = Rod(r["length_m"], r["mass_kg"], r["diameter_m"],
              1000.0 * 9.80665 * r["mass_kg"] / r["buoyancy_n"],  # density, kg/m^3
              r["exposed_length_m"], r["drag_coefficient"])
    truths = {}
    for m, p in nominal.modules.items():
        v = truth["vehicles"][p.name]
        truths[m] = VehicleTruth(p.name, tuple(v["linear_damping_factor"]),
                                 tuple(v["quadratic_damping_factor"]))
    return with_rod(nominal, rod, truths)


def identified_scenario(nominal: model.Scenario, identification: Mapping) -> model.Scenario:
    """The scenario with the identification's vehicle-wide estimates (held ones included)."""
    values = {p["name"]: float(p["estimate"]) for p in identification["parameters"]
              if p["scope"] == "vehicle"}
    present = {p.name for p in nominal.modules.values()}
    return scenario_with(nominal, {k: v for k, v in values.items()
                                   if k.partition(".")[0] in present})


def roll_rate_amplitude(sim_table) -> float:
    """The mean of A's roll-rate peaks after the release (rad/s)."""
    t = sim_table["t"].to_numpy()
    a = np.abs(sim_table["A.p"].to_numpy()[t >= 0.0])
    peaks = (a[1:-1] > a[:-2]) & (a[1:-1] >= a[2:]) & (a[1:-1] > 1e-3 * a.max())
    return float(np.mean(a[1:-1][peaks]))


def matching_value(nominal: model.Scenario, target: float, name: str, amplitude: float,
                   rpy_a_deg: tuple[float, float, float], step: float = 1e-3) -> float:
    """The value of the vehicle parameter ``name`` (``VEHICLE.PATH``) at which the nominal
    model's assembly has the equivalent linear roll damping ``target`` at ``amplitude``, all
    else nominal: what a fit that frees only ``name`` should find (the equivalent damping is
    linear in a damping coefficient)."""
    from model.parameters import nominal_value

    vehicle, _, path = name.partition(".")
    params = next(p for p in nominal.modules.values() if p.name == vehicle)
    x0 = nominal_value(params, path)
    e0 = equivalent(roll_damping(nominal, rpy_a_deg), amplitude)
    e1 = equivalent(roll_damping(scenario_with(nominal, {name: x0 + step}), rpy_a_deg),
                    amplitude)
    return x0 + (target - e0) * step / (e1 - e0)
