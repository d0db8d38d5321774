"""Integrate a scenario and return the pose table (docs/formats.md, "The model's Python API")."""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pandas as pd
from numpy.typing import NDArray
from scipy.integrate import odeint, solve_ivp

from model.errors import ModelError
from model.joints import constraint_errors
from model.rotation import continuous_sign, rotation_matrix, rpy_from_quat
from model.scenario import Scenario, SolverSettings
from model.system import System

Array = NDArray[np.float64]
POSE = ("x", "y", "z", "qw", "qx", "qy", "qz", "roll", "pitch", "yaw")
VELOCITY = ("u", "v", "w", "p", "q", "r")
LOADS = ("fx", "fy", "fz", "mx", "my", "mz")


@dataclass(frozen=True)
class Trajectory:
    """Raw integration result: sample times t (K,), states y (K, 13N), the system, and the
    solver statistics (number of right-hand-side evaluations)."""

    t: Array
    y: Array
    system: System
    nfev: int


def sample_times(duration: float, rate: float) -> Array:
    """0, 1/rate, ..., up to and including duration (when it falls on the grid)."""
    n = math.floor(duration * rate + 1e-9)
    return np.arange(n + 1) / rate


def integrate(system: System, t_out: Array, y0: Array | None = None) -> Trajectory:
    """Integrate the system over [0, t_out[-1]] and sample it at t_out (s).

    The horizon is split at the inputs' discontinuities so that each piece is smooth. Each
    piece is integrated with the scenario's method: ``"LSODA"`` is scipy.integrate.odeint
    (ODEPACK's LSODA, Adams orders up to 12 for this non-stiff problem, stepping in Fortran
    and interpolating at the output times), the others are scipy.integrate.solve_ivp
    (DOP853, RK45, RK23) with its dense output sampled at t_out.
    """
    settings = system.scenario.solver
    y = system.initial_state() if y0 is None else np.array(y0, dtype=float)
    t_out = np.asarray(t_out, dtype=float)
    t_end = float(t_out[-1])
    cuts = [c for c in system.breakpoints() if 0.0 < c < t_end]
    edges = [0.0, *cuts, t_end]
    out = np.empty((len(t_out), y.size))
    nfev = 0
    done = 0
    if t_out[0] == 0.0:
        out[0] = y
        done = 1
    fun = system.ode_function()
    for t0, t1 in itertools.pairwise(edges):
        if t1 <= t0:
            continue
        last = t1 == t_end
        k1 = len(t_out) if last else int(np.searchsorted(t_out, t1, side="left"))
        extra = k1 == done or t_out[k1 - 1] != t1
        t_eval = np.concatenate([t_out[done:k1], [t1]]) if extra else t_out[done:k1]
        ys, n_eval = _segment(system, fun, settings, t0, y, t_eval)
        nfev += n_eval
        out[done:k1] = ys[:-1] if extra else ys
        done = k1
        y = ys[-1]
    return Trajectory(t_out, out, system, nfev)


_SAME_TIME_S = 1e-9  # output times this close to a segment start (relative to max(1, |t|)), s


def _segment(system: System, fun: Callable[[float, Array], Array], settings: SolverSettings,
             t0: float, y0: Array, t_eval: Array) -> tuple[Array, int]:
    """States (len(t_eval), 13N) at t_eval >= t0 (increasing) and the number of evaluations.

    Output times within 1 ns of t0 (a breakpoint of the inputs that falls on an output
    sample, up to round-off) take the segment's initial state: the integrators need times
    that increase by more than round-off.
    """
    at_start = int(np.searchsorted(t_eval, t0 + _SAME_TIME_S * max(1.0, abs(t0)), side="right"))
    if at_start:
        if at_start == len(t_eval):
            return np.repeat(y0[None, :], at_start, axis=0), 0
        ys, n_eval = _segment(system, fun, settings, t0, y0, t_eval[at_start:])
        return np.concatenate([np.repeat(y0[None, :], at_start, axis=0), ys]), n_eval
    if settings.method == "LSODA":
        times = np.concatenate([[t0], t_eval])
        hmax = 0.0 if math.isinf(settings.max_step) else settings.max_step
        ys, info = odeint(fun, y0, times, rtol=settings.rtol, atol=settings.atol,
                          tfirst=True, full_output=True, hmax=hmax, mxstep=1_000_000)
        if info["message"] != "Integration successful.":
            raise ModelError(system.scenario.source,
                             f"integration failed after t = {t0:.6g} s ({info['message']}); "
                             "check the parameters or loosen [solver] rtol/atol")
        return ys[1:], int(info["nfe"][-1])
    sol = solve_ivp(fun, (t0, float(t_eval[-1])), y0, method=settings.method,
                    t_eval=t_eval, rtol=settings.rtol, atol=settings.atol,
                    max_step=settings.max_step)
    if sol.status != 0:
        raise ModelError(system.scenario.source,
                         f"integration failed at t = {sol.t[-1]:.6g} s ({sol.message}); "
                         "check the parameters or loosen [solver] rtol/atol")
    return sol.y.T, int(sol.nfev)


def to_table(traj: Trajectory, joint_loads: bool = True) -> pd.DataFrame:
    """The pose table of a trajectory: t, per module pose, Euler angles and nu, per joint the
    loads on module A at the joint point in A's frame (``joint_loads``: False leaves them
    out, for callers that read only the poses)."""
    system = traj.system
    n = system.n
    cols: dict[str, Array] = {"t": traj.t}
    p = traj.y[:, : 3 * n].reshape(-1, n, 3)
    u = traj.y[:, 3 * n : 7 * n].reshape(-1, n, 4)
    nu = traj.y[:, 7 * n :].reshape(-1, n, 6)
    for i, name in enumerate(system.names):
        q = continuous_sign(u[:, i] / np.linalg.norm(u[:, i], axis=1, keepdims=True))
        rpy = rpy_from_quat(q)
        values = np.column_stack([p[:, i], q, rpy])
        for k, c in enumerate(POSE):
            cols[f"{name}.{c}"] = values[:, k]
        for k, c in enumerate(VELOCITY):
            cols[f"{name}.{c}"] = nu[:, i, k]
    if system.joints.n and joint_loads:
        loads = system.joint_loads_batch(traj.t, traj.y)
        for j, jname in enumerate(system.joints.names):
            for k, c in enumerate(LOADS):
                cols[f"{jname}.{c}"] = loads[:, j, k]
    table = pd.DataFrame(cols)
    settings = system.scenario.solver
    pos_err, att_err = constraint_errors(system.joints, p, u, rotation_matrix(u))
    table.attrs["metadata"] = {
        "modules": list(system.names),
        "joints": list(system.joints.names),
        "thrusters": list(system.modules.thruster_names),
        "source": system.scenario.source,
        "solver": {
            "method": settings.method, "rtol": settings.rtol, "atol": settings.atol,
            "baumgarte_per_s": system.alpha, "path": system.path, "nfev": traj.nfev,
        },
        "max_joint_position_error_m": float(np.linalg.norm(pos_err, axis=-1).max(initial=0.0)),
        "max_joint_attitude_error_rad": float(np.linalg.norm(att_err, axis=-1).max(initial=0.0)),
        "joint_loads": "force (N) and moment (N m) the joint exerts on module A at the joint "
                       "point, in A's body frame",
        "frames": "NED, body x forward z down; quaternion [w,x,y,z] body->NED; ZYX Euler, rad",
    }
    return table


def simulate(scenario: Scenario, duration: float | None = None,
             rate: float | None = None, joint_loads: bool = True) -> pd.DataFrame:
    """Simulate a scenario; returns the pose table (docs/formats.md).

    Args:
        scenario: from model.load_scenario (or built in code).
        duration: s, overrides the scenario's.
        rate: output rate, Hz, overrides the scenario's.
        joint_loads: False: no joint-load columns (poses only; the identification's
            many simulations).
    """
    duration = scenario.duration if duration is None else float(duration)
    rate = scenario.rate if rate is None else float(rate)
    if not (math.isfinite(duration) and duration > 0):
        raise ModelError(scenario.source, f"duration must be > 0 s, got {duration}")
    if not (math.isfinite(rate) and rate > 0):
        raise ModelError(scenario.source, f"rate must be > 0 Hz, got {rate}")
    system = System(scenario)
    return to_table(integrate(system, sample_times(duration, rate)), joint_loads)
