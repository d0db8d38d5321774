"""One run's sweep: the scenario set up once, each parameter set simulated by the kernel.

A :class:`SweepPlan` holds what every simulation of a run shares: the run's simulated
scenario (initial state and inputs from the run-matched simulation), the output times, the
inputs' breakpoints and the initial state. :func:`simulate_values` turns parameter sets
(``{"VEHICLE.PATH": value}``, :func:`model.parameters.scenario_with`) into states at the
output times through :func:`pipeline.uncertainty.kernel.run_batch`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

import model
from model.kernels import pack
from model.parameters import scenario_with
from model.rotation import rpy_from_quat
from model.system import QUAT_GAIN, System
from pipeline.core.errors import PipelineError
from pipeline.uncertainty.kernel import run_batch

#: integration tolerances of the sweeps (far below any parameter effect; model.simulate uses
#: the scenario's, 1e-10 by default)
SWEEP_RTOL = 1e-8
SWEEP_ATOL = 1e-10


@dataclass(frozen=True)
class SweepPlan:
    """What the simulations of one run share.

    Attributes:
        scenario: the run's simulated scenario (nominal parameters).
        t_out: output times, s (sim time).
        edges: segment boundaries (0, the inputs' breakpoints, the end), s.
        y0: initial state (13 N,).
        ibuf: the kernel's integer buffer (the structure; the same for every parameter set).
        modules: module names, in state order.
        rtol, atol: integration tolerances.
    """

    scenario: model.Scenario
    t_out: np.ndarray
    edges: np.ndarray
    y0: np.ndarray
    ibuf: np.ndarray
    modules: tuple[str, ...]
    rtol: float = SWEEP_RTOL
    atol: float = SWEEP_ATOL


def _buffers(system: System) -> tuple[np.ndarray, np.ndarray]:
    ms, js, bs = system.modules, system.tree_joints, system.banded
    return pack(ms.M_RB, ms.M_A, ms.M_inv, ms.D_L, ms.D_Q, ms.r_g, ms.r_b, ms.W, ms.B,
                system.current, float(system.alpha), float(QUAT_GAIN), js.ia, js.ib,
                js.r_a, js.r_b, js.q_rel_conj, bs.pos, int(bs.bw), bs.row_j, bs.row_s,
                bs.col_j, bs.col_s)


def plan_sweep(scenario: model.Scenario, t_out: Sequence[float] | np.ndarray) -> SweepPlan:
    """The shared set-up of a run's sweep; ``t_out``: output times from 0, s (increasing)."""
    t_out = np.asarray(t_out, dtype=float)
    if t_out.size == 0 or t_out[0] < 0 or np.any(np.diff(t_out) < 0):
        raise PipelineError(None, "sweep output times must be >= 0 s and increasing")
    for key, signal in scenario.inputs.items():
        if signal.interpolation != "previous":
            raise PipelineError(scenario.source, f"input {key} is interpolated linearly; "
                                "a sweep needs piecewise-constant inputs (PWM steps)")
    system = System(scenario)
    t_end = float(t_out[-1])
    cuts = [float(c) for c in system.breakpoints() if 0.0 < c < t_end]
    edges = np.array([0.0, *cuts, t_end]) if t_end > 0 else np.array([0.0, 0.0])
    _, ibuf = _buffers(system)
    return SweepPlan(scenario, t_out, edges, system.initial_state(), ibuf, system.names)


Values = tuple[Mapping[str, float], Mapping[str, Mapping[str, float]]]


def parameter_buffers(plan: SweepPlan, values: Values) -> tuple[np.ndarray, np.ndarray]:
    """(fbuf, wrench per segment (S, N, 6)) of one parameter set: (``{"VEHICLE.PATH":
    value}``, ``{MODULE: {PATH: value}}``), as :func:`model.parameters.scenario_with`."""
    vehicle_values, module_values = values
    system = System(scenario_with(plan.scenario, dict(vehicle_values),
                                  {m: dict(v) for m, v in module_values.items()}))
    fbuf, _ = _buffers(system)
    taus = np.array([system.applied(t) for t in plan.edges[:-1]]).reshape(
        len(plan.edges) - 1, system.n, 6)
    return fbuf, taus


def simulate_values(plan: SweepPlan, sets: Sequence[Values]) -> np.ndarray:
    """States (S, K, 13 N) at ``plan.t_out`` of each parameter set.

    Raises:
        PipelineError: an integration that did not finish (the parameter set is named).
    """
    bufs = [parameter_buffers(plan, v) for v in sets]
    fbufs = np.stack([b[0] for b in bufs])
    taus = np.stack([b[1] for b in bufs])
    out, nfev = run_batch(fbufs, plan.ibuf, taus, plan.edges, plan.y0, plan.t_out,
                          plan.rtol, plan.atol)
    for k in np.flatnonzero((nfev < 0) | ~np.isfinite(out).all(axis=(1, 2))):
        raise PipelineError(plan.scenario.source, "the simulation did not finish for "
                            f"parameters {sets[int(k)]}; narrow their distributions")
    return out


def poses(plan: SweepPlan, states: np.ndarray) -> dict[str, np.ndarray]:
    """Per module ``NAME.pos``: positions (S, K, 3), m, and ``NAME.rpy``: ZYX Euler angles
    (S, K, 3), rad (the quaternion's sign does not matter to them)."""
    n = len(plan.modules)
    out: dict[str, np.ndarray] = {}
    for i, name in enumerate(plan.modules):
        u = states[:, :, 3 * n + 4 * i: 3 * n + 4 * i + 4]
        u = u / np.linalg.norm(u, axis=-1, keepdims=True)
        out[f"{name}.pos"] = states[:, :, 3 * i: 3 * i + 3]
        out[f"{name}.rpy"] = rpy_from_quat(u.reshape(-1, 4)).reshape(u.shape[0], u.shape[1], 3)
    return out
