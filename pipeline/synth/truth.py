"""The truth of the demo lab: how the real modules differ from the model, and its simulation.

The lab's model (vehicles/*.toml, scenarios/*.toml) is the paper's: Table I / III modules,
a massless, dragless rod and the Table IV thrust curve on perfectly aligned thrusters.
The truth, simulated with the same model code (``model.simulate``), differs on purpose:

- the rod is a third module rigidly joined between A and B: 500 g of steel (weight and
  buoyancy), its cross-flow drag and added mass; the modules are trimmed so that the
  assembly is neutral (each carries half the rod's net weight as extra buoyancy);
- every linear and quadratic damping coefficient is scaled by a drawn factor (the CFD
  estimates are off by tens of percent: quadratic drag larger, linear drag smaller);
- each thruster points a few degrees off its nominal axis and follows its vehicle's true
  thrust curve (near Table IV, weaker in reverse).
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import zlib
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray
from scipy.interpolate import CubicSpline

import model
from model.params import G_STANDARD
from model.rotation import continuous_sign
from pipeline.synth.config import SynthConfig, SynthError
from pipeline.synth.loadcell import TrueThrust

if TYPE_CHECKING:
    import pandas as pd

Array = NDArray[np.float64]
RHO_WATER = 1000.0  # kg/m^3
G = G_STANDARD  # m/s^2


def stream(seed: int, name: str) -> np.random.Generator:
    """An independent random stream for one named part of the campaign.

    Seeding by (seed, crc32(name)) keeps each part's draws fixed when other parts change
    size (e.g. a shorter run leaves the other runs' artifacts unchanged).
    """
    return np.random.default_rng([seed, zlib.crc32(name.encode())])


def signed(rng: np.random.Generator, low_high: tuple[float, float]) -> float:
    """A magnitude drawn uniformly from [low, high] with a random sign."""
    return float(rng.uniform(*low_high) * rng.choice([-1.0, 1.0]))


@dataclass(frozen=True)
class VehicleTruth:
    """How one vehicle type really behaves compared with its parameter file.

    Attributes:
        name: vehicle name (vehicles/<name>.toml).
        linear_factor: truth / model of [X_u, Y_v, Z_w, K_p, M_q, N_r].
        quadratic_factor: truth / model of [X_uu, ..., N_rr].
        thrust: the true thrust curve of its thruster (None without thruster).
    """

    name: str
    linear_factor: tuple[float, ...]
    quadratic_factor: tuple[float, ...]
    thrust: TrueThrust | None = None


@dataclass(frozen=True)
class Rod:
    """The connecting rod as a rigid body (paper section V-A).

    Attributes:
        length: distance between the module centres it joins, m.
        mass: kg.
        diameter: m.
        density: of its material, kg/m^3 (buoyancy = rho_water g mass / density).
        exposed_length: the part between the hulls where water flows across it, m.
        drag_coefficient: cross-flow C_d.
    """

    length: float
    mass: float
    diameter: float
    density: float
    exposed_length: float
    drag_coefficient: float

    @property
    def weight(self) -> float:
        """W = m g, N."""
        return self.mass * G

    @property
    def buoyancy(self) -> float:
        """B = rho_water g V with V = m / density, N."""
        return RHO_WATER * G * self.mass / self.density

    @property
    def net_weight(self) -> float:
        """W - B, N (the extra buoyancy the modules carry to trim the assembly neutral)."""
        return self.weight - self.buoyancy

    def module(self) -> model.ModuleParams:
        """The rod as a model module, body frame aligned with A's, the rod along y.

        Cross-flow (x, z) quadratic drag 1/2 rho C_d d l (eq. 28), linear drag 0.16 of it
        (eq. 29); added mass rho pi d^2/4 l across; inertia m L^2/12 about x and z (its axial
        inertia is floored at 1e-4 kg m^2, irrelevant for a rigidly held rod).
        """
        d, le = self.diameter, self.exposed_length
        dq = 0.5 * RHO_WATER * self.drag_coefficient * d * le
        # rotation about x or z through the centre: 1/2 rho C_d d * 2 int_0^{l/2} y^3 dy
        dq_rot = RHO_WATER * self.drag_coefficient * d * (le / 2) ** 4 / 4
        ma = RHO_WATER * math.pi * d**2 / 4 * le
        i_cross = self.mass * self.length**2 / 12
        quad = np.array([dq, 0.02 * dq, dq, dq_rot, 0.0, dq_rot])
        return model.ModuleParams(
            mass=self.mass,
            inertia=np.diag([i_cross, 1e-4, i_cross]),
            added_mass=np.diag([ma, 0.0, ma, 0.0, 0.0, 0.0]),
            linear_damping=0.16 * quad,
            quadratic_damping=quad,
            r_g=np.zeros(3),
            r_b=np.zeros(3),
            weight=self.weight,
            buoyancy=self.buoyancy,
            name="rod",
        )


def draw_vehicle_truth(seed: int, name: str, has_thruster: bool, config: SynthConfig,
                       K_L: float, K_Q: float) -> VehicleTruth:
    """Draw one vehicle's damping factors and (if it has a thruster) true thrust curve."""
    rng = stream(seed, f"vehicle/{name}")
    lin = tuple(round(float(v), 4) for v in rng.uniform(*config.damping_linear_factor, 6))
    quad = tuple(round(float(v), 4) for v in rng.uniform(*config.damping_quadratic_factor, 6))
    thrust = None
    if has_thruster:
        s = config.thrust_curve_spread
        kl = K_L * (1 + rng.uniform(-s, s))
        kq = K_Q * (1 + rng.uniform(-s, s))
        rev = rng.uniform(*config.reverse_ratio, 2)
        thrust = TrueThrust(K_L=float(f"{kl:.5g}"), K_Q=float(f"{kq:.5g}"),
                            K_L_reverse=float(f"{kl * rev[0]:.5g}"),
                            K_Q_reverse=float(f"{kq * rev[1]:.5g}"))
    return VehicleTruth(name, lin, quad, thrust)


def misaligned(direction: Array, yaw_deg: float, pitch_deg: float) -> Array:
    """``direction`` turned by ``yaw_deg`` about body z, then ``pitch_deg`` about body y."""
    cy, sy = math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))
    cp, sp = math.cos(math.radians(pitch_deg)), math.sin(math.radians(pitch_deg))
    rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    result: Array = rz @ ry @ np.asarray(direction, dtype=float)
    return result


def true_module(nominal: model.ModuleParams, truth: VehicleTruth, extra_buoyancy: float,
                misalignment_deg: Mapping[str, tuple[float, float]] | None = None
                ) -> model.ModuleParams:
    """The module as it really is: damping scaled, trimmed, thrusters misaligned and on
    their true curve. ``misalignment_deg`` maps thruster name -> (yaw, pitch) in degrees."""
    thrusters = []
    for th in nominal.thrusters:
        yaw, pitch = (misalignment_deg or {}).get(th.name, (0.0, 0.0))
        curve = th.curve
        if truth.thrust is not None:
            t = truth.thrust
            curve = model.ThrustCurve(t.K_L, t.K_Q, neutral=t.neutral, deadband=0.0,
                                      reverse=(t.K_L_reverse, t.K_Q_reverse))
        thrusters.append(model.Thruster(th.name, th.position,
                                        misaligned(th.direction, yaw, pitch), curve))
    return dataclasses.replace(
        nominal,
        linear_damping=np.asarray(nominal.linear_damping) * np.asarray(truth.linear_factor),
        quadratic_damping=np.asarray(nominal.quadratic_damping)
        * np.asarray(truth.quadratic_factor),
        buoyancy=nominal.buoyancy + extra_buoyancy,
        thrusters=tuple(thrusters),
    )


def with_rod(scenario: model.Scenario, rod: Rod, truths: Mapping[str, VehicleTruth],
             misalignment_deg: Mapping[str, tuple[float, float]] | None = None,
             initial: Mapping[str, model.InitialState] | None = None,
             inputs: Mapping[str, model.InputSignal] | None = None,
             duration: float | None = None, rate: float | None = None) -> model.Scenario:
    """The truth scenario of a nominal two-module scenario (modules A and B, one joint).

    The A-B joint (lever arm r_a = [0, L, 0] from A, r_b = 0, fixed q_rel) becomes
    A - rod - B: the rod's centre at [0, L/2, 0] in A's frame, its frame aligned with A's,
    B at the rod's far end with the same relative attitude. ``truths`` maps module name ->
    its vehicle truth; ``misalignment_deg`` maps ``MODULE.THRUSTER`` -> (yaw, pitch).
    """
    if set(scenario.modules) != {"A", "B"} or len(scenario.joints) != 1:
        raise SynthError("scenario", "the truth builder expects modules A and B and one joint")
    joint = scenario.joints[0]
    lever = np.asarray(joint.r_a, dtype=float)
    if joint.a != "A" or np.linalg.norm(joint.r_b) > 1e-12 or abs(lever[0]) + abs(lever[2]) > 0:
        raise SynthError("scenario", "the truth builder expects r_a = [0, L, 0] and r_b = 0")
    half = 0.5 * rod.net_weight
    mis = misalignment_deg or {}
    modules = {}
    for name in ("A", "B"):
        per = {k.split(".", 1)[1]: v for k, v in mis.items() if k.startswith(name + ".")}
        modules[name] = true_module(scenario.modules[name], truths[name], half, per)
    modules["rod"] = rod.module()
    mid = 0.5 * lever
    joints = (
        model.Joint("A_rod", "A", "rod", mid, np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0])),
        model.Joint("rod_B", "rod", "B", mid, np.zeros(3), np.asarray(joint.q_rel)),
    )
    return dataclasses.replace(
        scenario,
        modules=modules,
        joints=joints,
        initial=initial if initial is not None else scenario.initial,
        inputs=inputs if inputs is not None else scenario.inputs,
        duration=duration if duration is not None else scenario.duration,
        rate=rate if rate is not None else scenario.rate,
    )


def body_track(table: pd.DataFrame, body: str) -> tuple[Array, Array, Array]:
    """(t, position (n, 3), quaternion (n, 4)) of ``body`` from a model pose table."""
    t = table["t"].to_numpy(dtype=float)
    pos = table[[f"{body}.x", f"{body}.y", f"{body}.z"]].to_numpy(dtype=float)
    quat = table[[f"{body}.qw", f"{body}.qx", f"{body}.qy", f"{body}.qz"]].to_numpy(dtype=float)
    return t, pos, quat


def resample_track(t: Array, pos: Array, quat: Array, t_out: Array,
                   breaks: tuple[float, ...] = ()) -> tuple[Array, Array]:
    """Positions and unit quaternions at ``t_out`` from a coarser simulation output.

    Cubic splines (not-a-knot), one per piece between the ``breaks`` (input steps, where the
    acceleration jumps; each must be a sample of ``t``); the quaternion sign is made
    continuous first and the result renormalised. ``t_out`` must lie within ``t``.
    """

    if t_out.size and (t_out[0] < t[0] - 1e-9 or t_out[-1] > t[-1] + 1e-9):
        raise SynthError("truth", f"cannot resample {t_out[0]}..{t_out[-1]} s from "
                         f"{t[0]}..{t[-1]} s")
    q = continuous_sign(quat)
    p_out = np.empty((t_out.size, 3))
    q_out = np.empty((t_out.size, 4))
    edges = [t[0], *sorted(b for b in breaks if t[0] < b < t[-1]), t[-1]]
    for k, (lo, hi) in enumerate(itertools.pairwise(edges)):
        i0, i1 = np.searchsorted(t, [lo - 1e-9, hi + 1e-9])
        if i1 - i0 < 4:
            raise SynthError("truth", f"piece {lo}..{hi} s has fewer than 4 samples; "
                             "raise sim_rate_hz")
        last = k == len(edges) - 2
        sel = (t_out >= lo) & ((t_out <= hi) if last else (t_out < hi))
        p_out[sel] = CubicSpline(t[i0:i1], pos[i0:i1], axis=0)(t_out[sel])
        q_out[sel] = CubicSpline(t[i0:i1], q[i0:i1], axis=0)(t_out[sel])
    return p_out, q_out / np.linalg.norm(q_out, axis=1, keepdims=True)


def oscillation_period(t: Array, angle: Array, equilibrium: float) -> float:
    """Mean period of a decaying oscillation, s: twice the mean spacing of the
    (linearly interpolated) crossings of ``equilibrium``; NaN with fewer than 3 crossings."""
    x = np.asarray(angle, dtype=float) - equilibrium
    ok = np.isfinite(x)
    t, x = np.asarray(t, dtype=float)[ok], x[ok]
    s = np.signbit(x)
    idx = np.nonzero(s[1:] != s[:-1])[0]
    if idx.size < 3:
        return math.nan
    tc = t[idx] - x[idx] * (t[idx + 1] - t[idx]) / (x[idx + 1] - x[idx])
    return float(2.0 * np.mean(np.diff(tc)))
