"""Shared builders for the model tests: modules and scenarios made in code."""

from __future__ import annotations

from pathlib import Path

import numpy as np

import model
from model import InitialState, Joint, ModuleParams, Scenario, SolverSettings, ThrustCurve, Thruster
from model.composite import Composite
from model.rotation import quat_from_matrix, quat_from_rpy, rotation_matrix
from model.simulation import integrate, sample_times
from model.system import System

SCENARIOS = Path(model.__file__).parent / "scenarios"
CURVE = ThrustCurve(K_L=3.123e-2, K_Q=2.52e-4)


def make_module(rng: np.random.Generator | None = None, damping: bool = True,
                thrusters: int = 0, name: str = "m", r_g_zero: bool = False) -> ModuleParams:
    """A module with random but physical parameters (full inertia, full added mass)."""
    rng = np.random.default_rng(0) if rng is None else rng
    mass = rng.uniform(5.0, 20.0)
    a = rng.normal(size=(3, 3)) * 0.05
    inertia = np.diag(rng.uniform(0.1, 0.3, 3)) + a @ a.T
    b = rng.normal(size=(6, 6)) * 0.3
    added = np.diag(np.r_[rng.uniform(2, 8, 3), rng.uniform(0.005, 0.05, 3)]) + 0.1 * (b @ b.T)
    dl = rng.uniform(0.1, 2.0, 6) if damping else np.zeros(6)
    dq = rng.uniform(0.5, 10.0, 6) if damping else np.zeros(6)
    r_g = np.zeros(3) if r_g_zero else rng.normal(size=3) * 0.01
    r_b = r_g + np.array([0.0, 0.0, -0.01]) + rng.normal(size=3) * 0.003
    weight = mass * 9.80665
    ths = tuple(
        Thruster(f"T{k + 1}", rng.normal(size=3) * 0.1, rng.normal(size=3), CURVE)
        for k in range(thrusters)
    )
    return ModuleParams(mass=mass, inertia=inertia, added_mass=added, linear_damping=dl,
                        quadratic_damping=dq, r_g=r_g, r_b=r_b, weight=weight,
                        buoyancy=weight * rng.uniform(0.98, 1.02), thrusters=ths, name=name)


def chain_scenario(n: int, rng: np.random.Generator, damping: bool = True, loop: bool = False,
                   skew: bool = True, thrusters: int = 0, **solver) -> Scenario:
    """N heterogeneous modules in a chain (optionally closed into a loop), 3-D attitudes."""
    names = [f"M{i}" for i in range(n)]
    modules = {nm: make_module(rng, damping, thrusters, nm) for nm in names}
    joints = []
    if loop:
        # a planar polygon: module i at angle 2 pi i / n on a circle, the joint at the
        # midpoint of each side, random module attitudes (the lever arms follow).
        radius = 0.5
        ang = 2 * np.pi * np.arange(n) / n
        pos = np.stack([radius * np.cos(ang), radius * np.sin(ang), np.zeros(n)], axis=1)
        quats = [quat_from_rpy(*rng.uniform(-1, 1, 3)) if skew else np.array([1.0, 0, 0, 0])
                 for _ in range(n)]
        Rs = [model.rotation.rotation_matrix(q) for q in quats]
        for i in range(n):
            k = (i + 1) % n
            mid = 0.5 * (pos[i] + pos[k])
            q_rel = model.rotation.quat_multiply(model.rotation.quat_conjugate(quats[i]), quats[k])
            joints.append(Joint(f"J{i}", names[i], names[k], Rs[i].T @ (mid - pos[i]),
                                Rs[k].T @ (mid - pos[k]), q_rel))
        initial = {names[0]: InitialState(pos[0] + [0, 0, 2.0], quats[0], np.zeros(6))}
    else:
        for i in range(n - 1):
            rpy = rng.uniform(-1.2, 1.2, 3) if skew else np.zeros(3)
            joints.append(Joint(f"J{i}", names[i], names[i + 1],
                                rng.normal(size=3) * 0.2 + [0, 0.3, 0],
                                rng.normal(size=3) * 0.2 - [0, 0.3, 0], quat_from_rpy(*rpy)))
        initial = {names[0]: InitialState([0, 0, 2.0], quat_from_rpy(0.3, -0.2, 0.5),
                                          np.zeros(6))}
    return Scenario(modules=modules, joints=tuple(joints), initial=initial, duration=1.0,
                    rate=10.0, solver=SolverSettings(**solver))


def composite_for(system: System, y0: np.ndarray) -> tuple[Composite, np.ndarray]:
    """The composite rigid body of ``system``'s modules as placed in state ``y0``, in the
    first module's frame, and its initial state."""
    s = system.split(y0)
    R0 = s.R[0]
    r = (s.p - s.p[0]) @ R0  # R0^T (p_i - p_0), row-wise
    Q = np.einsum("ji,njk->nik", R0, s.R)
    comp = Composite.build(system.modules, r, Q)
    nu_c = s.nu[0]  # the reference module's frame is the composite frame
    return comp, np.concatenate([s.p[0], s.u[0], nu_c])


def assert_matches_composite(scenario: Scenario, duration: float, tol: float) -> None:
    """The multi-body simulation of a rigid ``scenario`` equals its composite rigid body
    (model.composite) to ``tol`` (m, rad, m/s) over ``duration`` s, having moved > 0.2 m."""
    system = System(scenario)
    t = sample_times(duration, 5.0)
    traj = integrate(system, t)
    comp, yc0 = composite_for(system, traj.y[0])
    yc = comp.integrate(yc0, t, np.array(scenario.current), system.applied)
    worst_p = worst_a = worst_v = 0.0
    for y_mb, y_c in zip(traj.y, yc, strict=True):
        s = system.split(y_mb)
        pos, Rm, nu_m = comp.module_states(y_c[:3], rotation_matrix(y_c[3:7]), y_c[7:])
        worst_p = max(worst_p, np.abs(s.p - pos).max())
        dR = np.einsum("nji,njk->nik", s.R, Rm)
        worst_a = max(worst_a, max(2 * np.linalg.norm(quat_from_matrix(d)[1:]) for d in dR))
        worst_v = max(worst_v, np.abs(s.nu - nu_m).max())
    # the motion is large (metres, radians), the agreement at integration tolerance
    moved = np.abs(traj.y[-1, :3 * system.n] - traj.y[0, :3 * system.n]).max()
    assert moved > 0.2
    print(f"composite: moved {moved:.3g} m, errors {worst_p:.2e} m {worst_a:.2e} rad {worst_v:.2e}")
    assert worst_p < tol, worst_p
    assert worst_a < tol, worst_a
    assert worst_v < tol, worst_v
