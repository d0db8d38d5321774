"""Model speed (the model's speed target): model.simulate against a dense eq. 16 and MuJoCo.

Measured side by side in one run, repetitions interleaved, medians of CPU time on one core
(BLAS/OpenMP threads pinned to 1 before numpy loads):

1. The hydrostatic scenario (model/scenarios/hydrostatic.toml), 60 s simulated, by
   - model.simulate: the public API, the pose table with joint loads (the fast path);
   - model integrate: model.simulation.integrate of a model.System (the dynamics only);
   - dense eq. 16: benchmarks/dense_baseline.py, recomputing sqrtm(inv(M)) and pinv at
     every right-hand-side evaluation, the same integrator and tolerances; its trajectory
     is checked against the model's;
   - MuJoCo: the same two bodies (mass, inertia, pose) as free bodies held by a weld
     equality, no fluid, default 2 ms semi-implicit Euler step, 30,000 steps; buoyancy's
     restoring moment is kept by a tiny child body at each centre of buoyancy carrying the
     buoyancy as gravity compensation (`gravcomp`), so the pair rolls as in the scenario
     (undamped: MuJoCo carries no added mass and no damping). Timed in C
     (mujoco.rollout) and as a Python mj_step loop.
   - model integrate, fluid-free bodies: the model on MuJoCo's physics (no added mass, no
     damping), for a like-for-like cost.
   Accuracy: joint residuals, deviation from a tight-tolerance run, and for MuJoCo its weld
   residual and its deviation from the model integrating the same fluid-free physics.
   Also: a tolerance sweep of the model path and the cost of one right-hand side.
2. Scaling: chains of N heterogeneous modules (thrust steps on every module), cost per
   simulated second for the model path and the dense baseline (stopped at N = 32 or after a
   run over --dense-limit s), with the log-log slope past N = 8.

Run: .venv/bin/python benchmarks/bench_model.py [--quick] [--reps N]
Results: printed tables and benchmarks/results/bench_model.json.
"""

from __future__ import annotations

import os

if __name__ == "__main__":  # "one core": must precede the first numpy import
    for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[_var] = "1"

import argparse
import dataclasses
import datetime as dt
import math
import platform
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from dense_baseline import DenseBaseline, eq16
from dense_baseline import rotation as dense_rotation
from numpy.typing import NDArray

import model
from model.rotation import quat_from_rpy, rotation_matrix, rpy_from_quat
from model.simulation import integrate, sample_times
from model.system import System
from pipeline.core.io import Provenance, write_json

try:  # optional: also pins BLAS pools that ignore the environment
    from threadpoolctl import threadpool_limits
except ImportError:  # pragma: no cover - not a project dependency
    threadpool_limits = None

Array = NDArray[np.float64]
ROOT = Path(__file__).resolve().parent.parent
HYDROSTATIC = ROOT / "model" / "scenarios" / "hydrostatic.toml"
RESULTS = Path(__file__).resolve().parent / "results" / "bench_model.json"
CHAIN_SIZES = (2, 4, 8, 16, 32, 64)
DENSE_MAX_N = 32
TARGET_S_PER_60S = 0.060  # 60 s of the hydrostatic scenario in < 60 ms
CB_MASS = 1e-4  # kg, the child body that carries the buoyancy in the MuJoCo model
G = 9.80665
FREE = "model integrate, fluid-free bodies"  # the physics MuJoCo integrates
TIGHT = {"method": "DOP853", "rtol": 1e-12, "atol": 1e-14}  # the accuracy reference


# --------------------------------------------------------------------------- timing


@dataclasses.dataclass
class Runs:
    """Repeated timings of one method (s) and the last result."""

    cpu: list[float] = dataclasses.field(default_factory=list)
    wall: list[float] = dataclasses.field(default_factory=list)
    result: Any = None

    def add(self, fn: Callable[[], Any]) -> None:
        w0, c0 = time.perf_counter(), time.process_time()
        self.result = fn()
        self.cpu.append(time.process_time() - c0)
        self.wall.append(time.perf_counter() - w0)

    @property
    def cpu_median(self) -> float:
        return statistics.median(self.cpu)

    @property
    def wall_median(self) -> float:
        return statistics.median(self.wall)


def merge_runs(runs: dict[str, Any], more: dict[str, Any]) -> None:
    """Add the repetitions in ``more`` to ``runs`` (times appended, latest result kept)."""
    for name, r in more.items():
        if name in runs:
            runs[name].cpu += r.cpu
            runs[name].wall += r.wall
            runs[name].result = r.result
        else:
            runs[name] = r


def interleaved(methods: dict[str, Callable[[], Any]], reps: int) -> dict[str, Runs]:
    """Run every method ``reps`` times, round-robin, so that load changes hit all alike."""
    runs = {name: Runs() for name in methods}
    for _ in range(reps):
        for name, fn in methods.items():
            runs[name].add(fn)
    return runs


# --------------------------------------------------------------------------- scenarios


def with_solver(scenario: model.Scenario, **changes: Any) -> model.Scenario:
    """The scenario with some [solver] settings changed."""
    return dataclasses.replace(scenario, solver=dataclasses.replace(scenario.solver, **changes))


def fluid_free(scenario: model.Scenario) -> model.Scenario:
    """The same bodies without fluid dynamics: no added mass, no damping, no current
    (weight and buoyancy kept): the physics the MuJoCo model integrates."""
    mods = {
        name: dataclasses.replace(p, added_mass=np.zeros((6, 6)), linear_damping=np.zeros(6),
                                  quadratic_damping=np.zeros(6))
        for name, p in scenario.modules.items()
    }
    return dataclasses.replace(scenario, modules=mods, current=(0.0, 0.0, 0.0))


def chain_modules(n: int) -> dict[str, model.ModuleParams]:
    """N heterogeneous modules: Table III's sphere scaled by s in 0.85..1.15 (mass ~ s^3,
    inertia ~ s^5, damping ~ s^2 / s^4 / s^5), a small product of inertia, weight and
    buoyancy 1 % apart, one T200 each (Table IV curve) off the CG and slightly skewed."""
    mods = {}
    for i in range(n):
        s = 0.85 + 0.3 * ((3 * i) % 5) / 4.0
        mass = 14.3 * s**3
        inertia = np.diag([0.13, 0.16, 0.16]) * s**5
        inertia[0, 1] = inertia[1, 0] = 0.004 * s**5 * (1.0 if i % 2 else -1.0)
        weight = mass * G
        thruster = model.Thruster(
            "T1", [0.0, 0.05 * ((i % 3) - 1), 0.0], [1.0, 0.1 * ((i % 2) - 0.5), 0.0],
            model.ThrustCurve(3.123e-2, 2.52e-4),
        )
        mods[f"M{i:02d}"] = model.ModuleParams(
            mass=mass, inertia=inertia,
            added_mass=[6.49 * s**3, 8.1 * s**3, 7.41 * s**3, 0.0074 * s**5, 0.0317 * s**5,
                        0.0453 * s**5],
            linear_damping=[0.61 * s**2, 3.0 * s**2, 1.9 * s**2, 0.05 * s**4, 0.0353 * s**4,
                            0.0764 * s**4],
            quadratic_damping=[3.8 * s**2, 18.9 * s**2, 12.1 * s**2, 0.0082 * s**5,
                               0.05 * s**5, 0.108 * s**5],
            r_g=[0.0, 0.0, 0.0], r_b=[0.0, 0.0, -0.0114 * s],
            weight=weight, buoyancy=weight * (1.0 + 0.01 * ((i % 3) - 1)),
            thrusters=(thruster,), name=f"chain{i}",
        )
    return mods


def chain_scenario(n: int, duration: float) -> model.Scenario:
    """A chain M00-M01-...: joint i 0.6 m long along y, lever arms slightly off-axis,
    relative attitudes alternating +-8 deg yaw and -5/0/+5 deg roll; every thruster steps
    from neutral to 1560..1590 us PWM at 0.5 s; M00 starts level at rest at 1 m depth."""
    mods = chain_modules(n)
    names = list(mods)
    joints = tuple(
        model.Joint(f"J{i:02d}", names[i], names[i + 1], r_a=[0.02 * ((i % 3) - 1), 0.3, 0.01],
                    r_b=[0.0, -0.3, -0.01],
                    q_rel=quat_from_rpy(math.radians(5.0 * ((i % 3) - 1)), 0.0,
                                        math.radians(8.0 if i % 2 else -8.0)))
        for i in range(n - 1)
    )
    inputs = {
        f"{name}.T1": model.InputSignal.steps("pwm", [(0.0, 1500.0), (0.5, 1560.0 + 10 * (i % 4))])
        for i, name in enumerate(names)
    }
    initial = {names[0]: model.InitialState([0.0, 0.0, 1.0], [1.0, 0.0, 0.0, 0.0])}
    return model.Scenario(mods, joints, initial, inputs, duration=duration, rate=50.0,
                          source=f"<chain of {n} modules>")


# --------------------------------------------------------------------------- MuJoCo


def _fmt(v: Any) -> str:
    return " ".join(f"{float(x):.12g}" for x in np.ravel(v))


def mujoco_xml(scenario: model.Scenario, y0: Array, timestep: float | None = None) -> str:
    """MJCF of the scenario's bodies, no fluid: world frame = NED (gravity +z), one free body
    per module at its CG (mass, inertia), a child body of CB_MASS kg at the CB whose
    gravity compensation carries the buoyancy B, and one weld equality per joint holding
    the initial relative pose. ``timestep``: None keeps MuJoCo's default (2 ms)."""
    names = list(scenario.modules)
    n = len(names)
    p, u = y0[: 3 * n].reshape(n, 3), y0[3 * n : 7 * n].reshape(n, 4)
    option = f'<option gravity="0 0 {G}"' + (f' timestep="{timestep}"' if timestep else "") + "/>"
    bodies = []
    for i, name in enumerate(names):
        mp = scenario.modules[name]
        inertia = mp.inertia
        full = [inertia[0, 0], inertia[1, 1], inertia[2, 2], inertia[0, 1], inertia[0, 2],
                inertia[1, 2]]
        gravcomp = (mp.buoyancy + CB_MASS * G) / (CB_MASS * G)
        bodies.append(
            f'<body name="{name}" pos="{_fmt(p[i])}" quat="{_fmt(u[i])}"><freejoint/>'
            f'<inertial pos="{_fmt(mp.r_g)}" mass="{mp.mass:.12g}" fullinertia="{_fmt(full)}"/>'
            f'<body name="{name}_cb" pos="{_fmt(mp.r_b)}" gravcomp="{gravcomp:.12g}">'
            f'<inertial pos="0 0 0" mass="{CB_MASS}" diaginertia="1e-10 1e-10 1e-10"/>'
            "</body></body>"
        )
    index = {name: i for i, name in enumerate(names)}
    welds = []
    for j in scenario.joints:
        ia, ib = index[j.a], index[j.b]
        rel = rotation_matrix(u[ia]).T @ (p[ib] - p[ia])
        welds.append(f'<weld name="{j.name}" body1="{j.a}" body2="{j.b}" '
                     f'relpose="{_fmt(rel)} {_fmt(j.q_rel)}"/>')
    return (f"<mujoco>{option}<worldbody>{''.join(bodies)}</worldbody>"
            f"<equality>{''.join(welds)}</equality></mujoco>")


class MujocoWeld:
    """The compiled MuJoCo model of a scenario and its initial state."""

    def __init__(self, scenario: model.Scenario, timestep: float | None = None) -> None:
        import mujoco

        self.mj = mujoco
        self.scenario = scenario
        self.y0 = System(scenario, path="reference").initial_state()
        self.model = mujoco.MjModel.from_xml_string(mujoco_xml(scenario, self.y0, timestep))
        self.data = mujoco.MjData(self.model)
        self.spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        self.state0 = np.empty(mujoco.mj_stateSize(self.model, self.spec))
        mujoco.mj_getState(self.model, self.data, self.state0, self.spec)
        assert mujoco.mj_stateSize(self.model, mujoco.mjtState.mjSTATE_TIME) == 1
        self.n = len(scenario.modules)

    @property
    def timestep(self) -> float:
        return float(self.model.opt.timestep)

    def steps(self, duration: float) -> int:
        return round(duration / self.timestep)

    def rollout(self, nstep: int) -> Array:
        """States (nstep, nstate) after each step from the initial state, stepped in C."""
        from mujoco import rollout

        state, _ = rollout.rollout(self.model, self.data, self.state0[None], nstep=nstep)
        return state[0]

    def loop(self, nstep: int) -> Array:
        """Final qpos after nstep mj_step calls from Python."""
        mj = self.mj
        mj.mj_setState(self.model, self.data, self.state0, self.spec)
        step, m, d = mj.mj_step, self.model, self.data
        for _ in range(nstep):
            step(m, d)
        return d.qpos.copy()

    def poses(self, states: Array) -> tuple[Array, Array]:
        """Positions (K, N, 3) and quaternions (K, N, 4) from rollout states."""
        qpos = states[:, 1 : 1 + 7 * self.n].reshape(-1, self.n, 7)
        return qpos[:, :, :3], qpos[:, :, 3:]

    def weld_residuals(self, states: Array) -> tuple[float, float]:
        """Largest joint-point position error (m) and relative-attitude error (rad)."""
        p, u = self.poses(states)
        R = rotation_matrix(u.reshape(-1, 4)).reshape(*u.shape[:2], 3, 3)
        index = {name: i for i, name in enumerate(self.scenario.modules)}
        pos_err, att_err = 0.0, 0.0
        for j in self.scenario.joints:
            ia, ib = index[j.a], index[j.b]
            c = (p[:, ia] + R[:, ia] @ j.r_a) - (p[:, ib] + R[:, ib] @ j.r_b)
            pos_err = max(pos_err, float(np.linalg.norm(c, axis=1).max()))
            d = np.einsum("kji,kjl->kil", R[:, ia], R[:, ib]) @ j.R_rel.T
            cos = np.clip((np.trace(d, axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0)
            att_err = max(att_err, float(np.arccos(cos).max()))
        return pos_err, att_err


# --------------------------------------------------------------------------- accuracy


def max_residuals(system: System, ys: Array) -> tuple[float, float]:
    """Largest joint position (m) and attitude (rad) errors over the samples."""
    res = [system.residuals(y) for y in ys]
    return (float(max(r[0].max() for r in res)), float(max(r[1].max() for r in res)))


def deviation(n: int, ys: Array, ref: Array) -> dict[str, float]:
    """Largest deviations of positions (m), quaternions (-) and velocities between two
    sampled state histories (K, 13N), and of module 0's roll (rad)."""
    q, qr = ys[:, 3 * n : 7 * n].reshape(-1, n, 4), ref[:, 3 * n : 7 * n].reshape(-1, n, 4)
    dq = np.minimum(np.abs(q - qr).max(axis=2), np.abs(q + qr).max(axis=2))
    roll = rpy_from_quat(q[:, 0])[:, 0]
    roll_ref = rpy_from_quat(qr[:, 0])[:, 0]
    return {
        "position_m": float(np.abs(ys[:, : 3 * n] - ref[:, : 3 * n]).max()),
        "quaternion": float(dq.max()),
        "velocity": float(np.abs(ys[:, 7 * n :] - ref[:, 7 * n :]).max()),
        "roll_A_rad": float(np.abs(np.angle(np.exp(1j * (roll - roll_ref)))).max()),
    }


# --------------------------------------------------------------------------- part 1


def bench_hydrostatic(duration: float, reps: int, dense_reps: int) -> dict[str, Any]:
    """The hydrostatic scenario by the four routes, accuracy and diagnostics."""
    sc = model.load_scenario(HYDROSTATIC)
    t_out = sample_times(duration, sc.rate)
    n = len(sc.modules)
    mjw = MujocoWeld(sc)
    nstep = mjw.steps(duration)
    # warm-up: load the compiled kernel, touch every path once
    model.simulate(sc, duration=0.5)
    DenseBaseline(sc).integrate(sample_times(0.05, sc.rate))
    mjw.rollout(10)
    mjw.loop(10)

    free_sc = fluid_free(sc)
    cheap = {
        "model.simulate": lambda: model.simulate(sc, duration=duration),
        "model integrate": lambda: integrate(System(sc), t_out),
        FREE: lambda: integrate(System(free_sc), t_out),
        "MuJoCo weld (rollout, C loop)": lambda: mjw.rollout(nstep),
        "MuJoCo weld (mj_step, Python loop)": lambda: mjw.loop(nstep),
    }
    runs = interleaved(cheap, max(reps - dense_reps, 0))
    both = interleaved({**cheap, "dense eq. 16": lambda: DenseBaseline(sc).integrate(t_out)},
                       dense_reps)
    merge_runs(runs, both)

    traj = runs["model integrate"].result
    y_dense, nfev_dense = runs["dense eq. 16"].result
    system = traj.system
    tight = integrate(System(with_solver(sc, **TIGHT)), t_out)
    accuracy = {
        "reference": "model fast path, DOP853 rtol 1e-12 atol 1e-14",
        "model integrate": {
            "residual_m_rad": max_residuals(system, traj.y),
            "vs_reference": deviation(n, traj.y, tight.y),
        },
        "dense eq. 16": {
            "residual_m_rad": max_residuals(system, y_dense),
            "vs_reference": deviation(n, y_dense, tight.y),
            "vs_model": deviation(n, y_dense, traj.y),
        },
    }
    table = runs["model.simulate"].result
    meta = table.attrs["metadata"]
    accuracy["model.simulate"] = {
        "residual_m_rad": (meta["max_joint_position_error_m"],
                           meta["max_joint_attitude_error_rad"]),
    }
    # MuJoCo: weld residual; deviation from the model integrating the same fluid-free bodies
    states = runs["MuJoCo weld (rollout, C loop)"].result
    free_ref = integrate(System(with_solver(free_sc, **TIGHT)), t_out)
    free = runs[FREE].result
    accuracy[FREE] = {"residual_m_rad": max_residuals(free.system, free.y),
                      "vs_reference": deviation(n, free.y, free_ref.y)}
    every = round(1.0 / (sc.rate * mjw.timestep))
    _, u_mj = mjw.poses(states)
    q_mj = np.concatenate([mjw.y0[3 * n : 3 * n + 4][None], u_mj[every - 1 :: every, 0]])
    k = min(len(q_mj), len(t_out))
    roll_mj = rpy_from_quat(q_mj[:k])[:, 0]
    roll_ref = rpy_from_quat(free_ref.y[:k, 3 * n : 3 * n + 4])[:, 0]
    accuracy["MuJoCo weld (rollout, C loop)"] = {
        "weld_residual_m_rad": mjw.weld_residuals(states),
        "roll_A_vs_fluid_free_model_rad": float(np.abs(roll_mj - roll_ref).max()),
        "roll_A_vs_fluid_free_model_first_10s_rad": float(
            np.abs(roll_mj - roll_ref)[: round(10 * sc.rate) + 1].max()),
        "roll_A_range_deg": [float(np.degrees(roll_mj.min())), float(np.degrees(roll_mj.max()))],
    }
    nfev = {"model.simulate": meta["solver"]["nfev"], "model integrate": traj.nfev,
            FREE: free.nfev, "dense eq. 16": nfev_dense}
    return {
        "scenario": str(HYDROSTATIC.relative_to(ROOT)),
        "duration_s": duration,
        "settings": {"method": sc.solver.method, "rtol": sc.solver.rtol, "atol": sc.solver.atol,
                     "baumgarte_per_s": sc.solver.baumgarte, "path": sc.solver.path,
                     "mujoco_timestep_s": mjw.timestep, "mujoco_steps": nstep,
                     "mujoco_integrator": str(mjw.mj.mjtIntegrator(mjw.model.opt.integrator))},
        "runs": {name: {"cpu_s": r.cpu, "wall_s": r.wall, "nfev": nfev.get(name)}
                 for name, r in runs.items()},
        "accuracy": accuracy,
        "_runs": runs,
        "_tight": tight.y,
    }


def bench_tolerances(duration: float, reps: int, tight: Array) -> list[dict[str, Any]]:
    """The model path (integrate) at looser tolerances: cost, residual, deviation from the
    tight-tolerance states ``tight`` (K, 13N) sampled at the scenario's rate."""
    sc = model.load_scenario(HYDROSTATIC)
    t_out = sample_times(duration, sc.rate)
    n = len(sc.modules)
    settings = [(sc.solver.rtol, sc.solver.atol), (1e-8, 1e-10), (1e-6, 1e-8)]
    methods = {f"{r:g}/{a:g}": (lambda r=r, a=a: integrate(System(with_solver(sc, rtol=r, atol=a)),
                                                           t_out))
               for r, a in settings}
    runs = interleaved(methods, reps)
    rows = []
    for (rtol, atol), (name, r) in zip(settings, runs.items(), strict=True):
        traj = r.result
        rows.append({"method": sc.solver.method, "rtol": rtol, "atol": atol, "cpu_s": r.cpu,
                     "wall_s": r.wall,
                     "nfev": traj.nfev, "residual_m_rad": max_residuals(traj.system, traj.y),
                     "vs_reference": deviation(n, traj.y, tight), "name": name})
    return rows


def ode_function(system: System) -> Callable[[float, Array], Array]:
    """The callable the model's integrator steps (System.rhs where there is no other)."""
    return getattr(system, "ode_function", lambda: system.rhs)()


def bench_rhs(calls: int) -> dict[str, float]:
    """Cost of one right-hand-side evaluation (us, CPU) at a perturbed hydrostatic state."""
    sc = model.load_scenario(HYDROSTATIC)
    fast, ref, dense = System(sc), System(sc, path="reference"), DenseBaseline(sc)
    rng = np.random.default_rng(1)
    y = dense.y0 + 1e-3 * rng.standard_normal(dense.y0.size)
    funcs = {"model fast (ode_function)": ode_function(fast),
             "model reference (path=reference)": ode_function(ref),
             "dense eq. 16 (DenseBaseline.rhs)": dense.rhs}
    cost: dict[str, list[float]] = {name: [] for name in funcs}
    chunk = max(calls // 5, 1)
    for _ in range(5):
        for name, f in funcs.items():
            c0 = time.process_time()
            for _ in range(chunk):
                f(0.0, y)
            cost[name].append((time.process_time() - c0) / chunk * 1e6)
    return {name: statistics.median(v) for name, v in cost.items()}


# --------------------------------------------------------------------------- part 2


def bench_scaling(sizes: tuple[int, ...], duration: float, reps: int,
                  dense_limit: float) -> list[dict[str, Any]]:
    """Chains of N modules: model integrate (reps, interleaved) and the dense baseline (once,
    while N <= DENSE_MAX_N and no earlier dense run took over dense_limit s)."""
    rows = []
    dense_on = True
    integrate(System(chain_scenario(3, 0.1)), sample_times(0.1, 50.0))  # warm-up
    for n in sizes:
        sc = chain_scenario(n, duration)
        t_out = sample_times(duration, sc.rate)
        methods: dict[str, Callable[[], Any]] = {"model": lambda sc=sc, t=t_out:
                                                 integrate(System(sc), t)}
        runs = interleaved(methods, max(reps - 1, 0))
        if dense_on and n <= DENSE_MAX_N:
            methods["dense"] = lambda sc=sc, t=t_out: DenseBaseline(sc).integrate(t)
        last = interleaved(methods, 1)
        merge_runs(runs, last)
        traj = runs["model"].result
        row: dict[str, Any] = {
            "n": n, "duration_s": duration,
            "model": {"cpu_s": runs["model"].cpu, "wall_s": runs["model"].wall,
                      "nfev": traj.nfev,
                      "residual_m_rad": max_residuals(traj.system, traj.y)},
            "per_evaluation_us": per_evaluation(sc, t=1.0),
        }
        if "dense" in runs:
            y_dense, nfev = runs["dense"].result
            row["dense"] = {"cpu_s": runs["dense"].cpu, "wall_s": runs["dense"].wall,
                            "nfev": nfev, "vs_model": deviation(n, y_dense, traj.y)}
            dense_on = runs["dense"].cpu_median <= dense_limit
        rows.append(row)
    return rows


def per_evaluation(sc: model.Scenario, t: float) -> dict[str, float]:
    """CPU us of one model right-hand side (the integrator's callable) and of the dense
    baseline's eq. 16 solve alone (sqrtm, inv, solve, pinv), at the initial state."""
    fun = ode_function(System(sc))
    dense = DenseBaseline(sc)
    y = dense.y0
    _, u, nu = dense.split(y)
    R = np.array([dense_rotation(q) for q in u])
    S = dense.forces(t, R, nu)
    A, b = dense.rows(y, R)

    def cost(f: Callable[[], Any], calls: int) -> float:
        f()
        samples = []
        for _ in range(3):
            c0 = time.process_time()
            for _ in range(calls):
                f()
            samples.append((time.process_time() - c0) / calls * 1e6)
        return statistics.median(samples)

    calls = max(2, round(2e4 / (sc_size := 6 * len(sc.modules)) ** 1.5))
    return {"model_rhs": cost(lambda: fun(t, y), 200),
            "dense_eq16": cost(lambda: eq16(dense.M, S, A, b), calls),
            "dense_eq16_calls": calls, "size_6N": sc_size}


def loglog_slope(ns: list[int], costs: list[float], n_min: int = 8) -> float | None:
    """Least-squares slope of log(cost) against log(N) over N >= n_min (None: < 2 points)."""
    pts = [(math.log(n), math.log(c)) for n, c in zip(ns, costs, strict=True) if n >= n_min]
    if len(pts) < 2:
        return None
    x, y = np.array(pts).T
    return float(np.polyfit(x, y, 1)[0])


# --------------------------------------------------------------------------- report


def machine() -> dict[str, Any]:
    cpu = platform.processor()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"cpu": cpu, "cores": os.cpu_count(), "python": platform.python_version(),
            "numpy": np.__version__, "platform": platform.platform(),
            "load_average": os.getloadavg(),
            "threads_env": {v: os.environ.get(v) for v in ("OMP_NUM_THREADS",
                                                           "OPENBLAS_NUM_THREADS")}}


def print_hydrostatic(h: dict[str, Any]) -> dict[str, float]:
    runs: dict[str, Runs] = h["_runs"]
    dur = h["duration_s"]
    base = runs["model.simulate"].cpu_median
    mj = runs["MuJoCo weld (rollout, C loop)"].cpu_median
    s = h["settings"]
    print(f"\n1. Hydrostatic scenario, {dur:g} s simulated; CPU time on one core, median of "
          f"{len(runs['model.simulate'].cpu)} interleaved runs ({len(runs['dense eq. 16'].cpu)} "
          "for the dense baseline)")
    print(f"   integrator {s['method']} rtol {s['rtol']:g} atol {s['atol']:g}, Baumgarte "
          f"{s['baumgarte_per_s']:g}/s, path {s['path']!r}; MuJoCo {s['mujoco_integrator']} "
          f"dt {s['mujoco_timestep_s'] * 1e3:g} ms x {s['mujoco_steps']}")
    print(f"   {'method':36s} {'CPU s':>9s} {'wall s':>9s} {'ms/sim s':>9s} {'x real':>8s} "
          f"{'nfev':>7s} {'/simulate':>9s} {'/MuJoCo':>8s}")
    ratios = {}
    for name, r in runs.items():
        c = r.cpu_median
        nfev = h["runs"][name]["nfev"]
        print(f"   {name:36s} {c:9.4f} {r.wall_median:9.4f} {1e3 * c / dur:9.3f} "
              f"{dur / c:8.0f} {nfev if nfev else '':>7} {c / base:9.3g} {c / mj:8.3g}")
        ratios[name] = c / base
    integ = runs["model integrate"].cpu_median
    print(f"   dense / model integrate = {runs['dense eq. 16'].cpu_median / integ:.1f}; "
          f"model integrate / MuJoCo (C) = {integ / mj:.2f}; model.simulate / MuJoCo (C) = "
          f"{base / mj:.2f}")
    scaled = base * 60.0 / dur
    print(f"   target: 60 s in < {TARGET_S_PER_60S * 1e3:.0f} ms -> model.simulate takes "
          f"{scaled * 1e3:.0f} ms per 60 s ({'met' if scaled < TARGET_S_PER_60S else 'NOT met'}"
          f"); faster than MuJoCo per simulated second: "
          f"{'yes' if base < mj else 'no'} (model integrate: {'yes' if integ < mj else 'no'})")
    a = h["accuracy"]
    print(f"   accuracy (reference: {a['reference']}):")
    for name in ("model integrate", "dense eq. 16", FREE):
        r = a[name]
        dev = r["vs_reference"]
        print(f"     {name}:\n       joint residual {r['residual_m_rad'][0]:.2e} m "
              f"{r['residual_m_rad'][1]:.2e} rad; vs reference: position {dev['position_m']:.2e}"
              f" m, quaternion {dev['quaternion']:.2e}, roll_A {dev['roll_A_rad']:.2e} rad")
    d = a["dense eq. 16"]["vs_model"]
    print(f"     dense vs model trajectory: position {d['position_m']:.2e} m, quaternion "
          f"{d['quaternion']:.2e}, velocity {d['velocity']:.2e} (m/s, rad/s)")
    m = a["MuJoCo weld (rollout, C loop)"]
    print(f"     MuJoCo weld residual {m['weld_residual_m_rad'][0]:.2e} m "
          f"{m['weld_residual_m_rad'][1]:.2e} rad; roll_A vs the model on the same fluid-free "
          f"bodies: {m['roll_A_vs_fluid_free_model_first_10s_rad']:.2e} rad over 10 s, "
          f"{m['roll_A_vs_fluid_free_model_rad']:.2e} rad over {dur:g} s (roll range "
          f"{m['roll_A_range_deg'][0]:.1f}..{m['roll_A_range_deg'][1]:.1f} deg)")
    return ratios


def print_tolerances(rows: list[dict[str, Any]], duration: float) -> None:
    print(f"\n   model integrate ({rows[0]['method']}) vs tolerance ({duration:g} s simulated; "
          "reference DOP853 rtol 1e-12):")
    print(f"   {'rtol/atol':>12s} {'ms/sim s':>9s} {'nfev':>7s} {'residual m':>11s} "
          f"{'residual rad':>12s} {'dev pos m':>10s} {'dev roll rad':>12s}")
    for r in rows:
        c = statistics.median(r["cpu_s"])
        print(f"   {r['name']:>12s} {1e3 * c / duration:9.3f} {r['nfev']:7d} "
              f"{r['residual_m_rad'][0]:11.2e} {r['residual_m_rad'][1]:12.2e} "
              f"{r['vs_reference']['position_m']:10.2e} {r['vs_reference']['roll_A_rad']:12.2e}")


def print_rhs(cost: dict[str, float], nfev: int, integ_cpu: float) -> None:
    print("\n   one right-hand-side evaluation (CPU us, median):")
    for name, c in cost.items():
        print(f"     {name:36s} {c:10.1f}")
    fast = cost["model fast (ode_function)"]
    per_eval = integ_cpu / nfev * 1e6
    print(f"     model integrate per evaluation     {per_eval:10.1f}  (rhs {fast:.1f} + "
          f"integrator/Python {per_eval - fast:.1f})")


def print_scaling(rows: list[dict[str, Any]]) -> dict[str, float | None]:
    print(f"\n2. Chains of N heterogeneous modules, {rows[0]['duration_s']:g} s simulated each "
          "(thrust steps at 0.5 s); model and dense: CPU s per simulated second; per "
          "evaluation: CPU us of the model's right-hand side and of the dense eq. 16 solve alone")
    print(f"   {'N':>4s} {'model':>9s} {'nfev':>6s} {'dense':>9s} {'nfev':>6s} "
          f"{'dense/model':>11s} {'model rhs us':>12s} {'eq16 us':>10s} "
          f"{'residual m':>10s} {'dense-model m':>13s}")
    for r in rows:
        mc = statistics.median(r["model"]["cpu_s"]) / r["duration_s"]
        pe = r["per_evaluation_us"]
        tail = (f" {pe['model_rhs']:12.1f} {pe['dense_eq16']:10.0f}"
                f" {r['model']['residual_m_rad'][0]:10.2e}")
        if "dense" in r:
            dc = statistics.median(r["dense"]["cpu_s"]) / r["duration_s"]
            print(f"   {r['n']:4d} {mc:9.4f} {r['model']['nfev']:6d} {dc:9.3f}"
                  f" {r['dense']['nfev']:6d} {dc / mc:11.1f}{tail}"
                  f" {r['dense']['vs_model']['position_m']:13.2e}")
        else:
            print(f"   {r['n']:4d} {mc:9.4f} {r['model']['nfev']:6d} {'(not run)':>9s}"
                  f" {'':6s} {'':11s}{tail}")
    ns = [r["n"] for r in rows]
    slopes = {
        "model": loglog_slope(ns, [statistics.median(r["model"]["cpu_s"]) for r in rows]),
        "dense": loglog_slope([r["n"] for r in rows if "dense" in r],
                              [statistics.median(r["dense"]["cpu_s"]) for r in rows
                               if "dense" in r]),
    }
    slopes["model_rhs"] = loglog_slope(ns, [r["per_evaluation_us"]["model_rhs"] for r in rows])
    slopes["dense_eq16"] = loglog_slope(ns, [r["per_evaluation_us"]["dense_eq16"] for r in rows])
    print("   log-log slope vs N for N >= 8: " + ", ".join(
        f"{k} {v:.2f}" if v is not None else f"{k} n/a (fewer than 2 sizes)"
        for k, v in slopes.items()))
    return slopes


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true",
                    help="short version: 10 s hydrostatic, chains up to N = 16, 1 repetition")
    ap.add_argument("--reps", type=int, default=None, help="repetitions of the cheap methods")
    ap.add_argument("--dense-limit", type=float, default=20.0,
                    help="stop the dense chain runs after one takes longer (CPU s)")
    ap.add_argument("--out", type=Path, default=RESULTS, help="JSON results file")
    ap.add_argument("--hydro-duration", type=float, default=None,
                    help="hydrostatic simulated time, s (default 60, quick 10)")
    ap.add_argument("--sizes", type=int, nargs="+", default=None,
                    help=f"chain sizes N (default {' '.join(map(str, CHAIN_SIZES))})")
    ap.add_argument("--chain-duration", type=float, default=None,
                    help="simulated time per chain, s (default 2, quick 1)")
    args = ap.parse_args(argv)
    if args.quick:
        hydro_s, reps, dense_reps, sizes, chain_s, rhs_calls = 10.0, 1, 1, (2, 4, 8, 16), 1.0, 500
    else:
        hydro_s, reps, dense_reps, sizes, chain_s, rhs_calls = 60.0, 5, 2, CHAIN_SIZES, 2.0, 2000
    reps = args.reps or reps
    hydro_s = args.hydro_duration or hydro_s
    sizes = tuple(args.sizes) if args.sizes else sizes
    chain_s = args.chain_duration or chain_s
    if args.reps is not None and args.reps < 5:
        rhs_calls = 100 * args.reps
    dense_reps = min(dense_reps, reps)
    limits = threadpool_limits(1) if threadpool_limits is not None else None
    started = dt.datetime.now(dt.UTC)
    info = machine()
    print(f"bench_model {started.isoformat(timespec='seconds')}  {info['cpu']}, "
          f"{info['cores']} cores, load {info['load_average'][0]:.2f}, BLAS threads pinned to 1 "
          f"({'threadpoolctl' if limits is not None else 'environment variables'})")
    hydro = bench_hydrostatic(hydro_s, reps, dense_reps)
    ratios = print_hydrostatic(hydro)
    tol = bench_tolerances(hydro_s, max(reps // 2, 1), hydro["_tight"])
    print_tolerances(tol, hydro_s)
    rhs = bench_rhs(rhs_calls)
    print_rhs(rhs, hydro["runs"]["model integrate"]["nfev"],
              hydro["_runs"]["model integrate"].cpu_median)
    scaling = bench_scaling(sizes, chain_s, max(reps // 2, 1), args.dense_limit)
    slopes = print_scaling(scaling)
    hydro.pop("_runs")
    hydro.pop("_tight")
    document = {
        "started_utc": started.isoformat(timespec="seconds"),
        "elapsed_s": (dt.datetime.now(dt.UTC) - started).total_seconds(),
        "machine": info, "quick": args.quick, "hydrostatic": hydro,
        "ratios_to_model_simulate": ratios, "tolerance_sweep": tol, "rhs_us": rhs,
        "scaling": scaling, "scaling_slope_n_ge_8": slopes,
    }
    write_json(args.out, document,
               Provenance("bench_model", inputs=(str(HYDROSTATIC),),
                          parameters={"quick": args.quick, "reps": reps,
                                      "dense_reps": dense_reps, "sizes": list(sizes),
                                      "chain_duration_s": chain_s,
                                      "dense_limit_s": args.dense_limit}),
               kind="benchmark")
    print(f"\nresults: {args.out}  ({document['elapsed_s']:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
