"""Generated runs for the adequacy verdict's tests (tests/identify/test_adequacy.py) and
benchmark (benchmarks/bench_adequacy.py): one thrust step or one free decay of the paper's
modules, measured through AR(2) tracking noise, and fitted as
:mod:`identify_generated` fits its cases.

- ``rod=False``: the truth is the project's own model (setting a: the verdict should say
  "explained" on at most 5 % of the fits, its family-wise level);
- ``rod=True``: the truth has what the fitted model lacks, the generator's rod with its
  mass, buoyancy, drag and added mass (:func:`pipeline.synth.truth.with_rod`) between the
  modules of the model's massless rod (setting c).

The AR(2) noise (:data:`AR`, poles at 0.8 +- 0.2 i: correlated over some 10 samples at
50 Hz, as filtered motion capture is) is drawn per position axis and attitude angle, the
held segment before the event included.
"""

from __future__ import annotations

import dataclasses
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.signal import lfilter

import model
from model.parameters import scenario_with
from model.rotation import quat_multiply, rotation_matrix
from pipeline.compare.compare import CompareOptions, compare
from pipeline.core.posetable import pose_frame, positions, quaternions
from pipeline.identify.adequacy import Adequacy, assess
from pipeline.identify.fit import FitResult, identify
from pipeline.identify.free import ALIGNMENT, FreeParameter
from pipeline.identify.pool import SimulationPool
from pipeline.identify.problem import RunProblem, prepare
from pipeline.runsim.simulate import simulate_run
from pipeline.synth.lab import load_lab
from pipeline.synth.truth import VehicleTruth, with_rod

sys.path.insert(0, str(Path(__file__).resolve().parent))
import identify_generated as g

AR = (1.6, -0.68)  # x_t = 1.6 x_(t-1) - 0.68 x_(t-2) + eps_t
SIGMA_P = 0.0002  # m, the AR noise's marginal sd, positions
SIGMA_A = math.radians(0.03)  # rad, the same, attitude angles


def ar_noise(rng: np.random.Generator, sd: float, shape: tuple[int, int]) -> np.ndarray:
    """AR(:data:`AR`) noise of marginal sd ``sd`` along axis 0 (a burn-in of 200 dropped)."""
    burn = 200
    x = lfilter([1.0], [1.0, -AR[0], -AR[1]], rng.normal(size=(shape[0] + burn, shape[1])),
                axis=0)[burn:]
    return x * (sd / x.std(axis=0, ddof=1).mean()) if shape[0] > 1 else x * sd


def measured(truth: pd.DataFrame, seed: int, hold_s: float) -> pd.DataFrame:
    """The truth, held still for ``hold_s`` before it starts, through AR noise."""
    rng = np.random.default_rng(seed)
    n_hold = round(hold_s * g.RATE)
    n = n_hold + len(truth)
    t = np.arange(n) / g.RATE
    poses = {}
    for b in ("A", "B"):
        p, q = positions(truth, b), quaternions(truth, b)
        p = np.vstack([np.repeat(p[:1], n_hold, 0), p]) + ar_noise(rng, SIGMA_P, (n, 3))
        dq = np.column_stack([np.ones(n), ar_noise(rng, SIGMA_A / 2.0, (n, 3))])
        q = quat_multiply(np.vstack([np.repeat(q[:1], n_hold, 0), q]), dq)
        poses[b] = (p, q / np.linalg.norm(q, axis=1, keepdims=True))
    return pose_frame(t, poses)


@dataclass(frozen=True)
class Case:
    """One generated run, its fit and the verdict.

    Attributes:
        fit: the fit. problem: the run's problem. adequacy: the verdict. truth: parameter
        name -> true value (of what the model has). params: the free parameters.
    """

    fit: FitResult
    problem: RunProblem
    adequacy: Adequacy
    truth: dict[str, float]
    params: tuple[FreeParameter, ...]

    @property
    def flagged(self) -> bool:
        return not self.adequacy.adequate

    def misses(self) -> bool:
        """Whether any fitted parameter's 95 % interval misses its truth."""
        names = [p.name for p in self.params]
        for k, j in enumerate(self.fit.fitted):
            name = names[j]
            if name in self.truth and abs(self.fit.x[j] - self.truth[name]) > \
                    1.959964 * self.fit.covariance.sd[k]:
                return True
        return False


def _rodded(true_scenario: model.Scenario) -> model.Scenario:
    """The truth with the generator's rod between A and B (damping as the model's)."""
    same = VehicleTruth("same", (1.0,) * 6, (1.0,) * 6)
    j = true_scenario.joints[0]
    # the builder wants the lever all on A's side: B's centre r_a - R_rel r_b from A's
    lever = np.round(np.asarray(j.r_a, dtype=float)
                     - rotation_matrix(np.asarray(j.q_rel)) @ np.asarray(j.r_b, dtype=float),
                     12) + 0.0
    joint = dataclasses.replace(j, r_a=lever, r_b=np.zeros(3))
    return with_rod(dataclasses.replace(true_scenario, joints=(joint,)), load_lab().rod,
                    {"A": same, "B": same})


def step_case(seed: int, noise_seed: int, rod: bool = False, duration_s: float = 8.0,
              workers: int | None = 1) -> Case:
    """A thrust step as :func:`identify_generated.step_case` draws it from ``seed`` (surge
    damping, A.T1's misalignment), through AR noise from ``noise_seed``."""
    rng = np.random.default_rng(2000 + seed)
    nominal = g.scenario("hydrodynamic_identical.toml")
    params = nominal.modules["A"]
    x_u, n_r = params.linear_damping[0], params.linear_damping[5]

    def signed() -> float:
        return float(rng.choice([-1.0, 1.0]) * rng.uniform(0.5, 2.0))

    yaw, pitch = signed(), signed()
    vehicle = params.name
    truth = {f"{vehicle}.linear_damping.X_u": x_u * rng.uniform(0.6, 0.9),
             f"{vehicle}.linear_damping.N_r": n_r,
             "runs.step.A.T1.yaw_deg": yaw, "runs.step.A.T1.pitch_deg": pitch}
    true_scenario = scenario_with(
        nominal, {f"{vehicle}.linear_damping.X_u": truth[f"{vehicle}.linear_damping.X_u"]},
        {"A": {"thrusters.T1.yaw_deg": yaw, "thrusters.T1.pitch_deg": pitch}})
    if rod:
        true_scenario = _rodded(true_scenario)
    table = model.simulate(true_scenario, duration=duration_s, rate=g.RATE)
    meas = measured(table, noise_seed, hold_s=0.0)  # the scenario rests 2 s before its step
    pwm = pd.DataFrame({"t": meas["t"].to_numpy(),
                        **{k: [sig(x) for x in meas["t"].to_numpy()]
                           for k, sig in nominal.inputs.items()}})
    sim = simulate_run(nominal, "hydrodynamic", ["A", "B"], meas, pwm=pwm)
    cmp = compare(sim.table, meas, ["A", "B"], "hydrodynamic", sim.record.event, (),
                  sim.record, CompareOptions(), run="step")
    problem = prepare("step", "hydrodynamic", sim.scenario, sim.table, meas, cmp)
    free_params = (
        g.free(f"{vehicle}.linear_damping.X_u", vehicle, "linear_damping.X_u", x_u),
        g.free(f"{vehicle}.linear_damping.N_r", vehicle, "linear_damping.N_r", n_r),
        g.free("runs.step.A.T1.yaw_deg", None, "thrusters.T1.yaw_deg", 0.0, "step", "A"),
        g.free("runs.step.A.T1.pitch_deg", None, "thrusters.T1.pitch_deg", 0.0, "step", "A"),
        *(g.free(f"runs.step.alignment.{k}", None, f"alignment.{k}", 0.0, "step")
          for k in ALIGNMENT[1:]))
    with SimulationPool([problem], workers) as pool:
        fit = identify([problem], free_params, pool)
    return Case(fit, problem, assess([problem], fit.residuals), truth, free_params)


def decay_case(seed: int, noise_seed: int, rod: bool = False, duration_s: float = 10.0,
               workers: int | None = 1) -> Case:
    """A free decay as :func:`identify_generated.decay_case` draws it from ``seed`` (roll
    damping factors), through AR noise from ``noise_seed`` (4 s held before release)."""
    rng = np.random.default_rng(1000 + seed)
    nominal = g.scenario("hydrostatic.toml")
    params = nominal.modules["A"]
    k_p, k_pp = params.linear_damping[3], params.quadratic_damping[3]
    truth = {"hydrostatic.linear_damping.K_p": k_p * rng.uniform(0.6, 0.9),
             "hydrostatic.quadratic_damping.K_pp": k_pp * rng.uniform(1.2, 1.5)}
    true_scenario = scenario_with(nominal, truth)
    if rod:
        true_scenario = _rodded(true_scenario)
    table = model.simulate(true_scenario, duration=duration_s, rate=g.RATE)
    meas = measured(table, noise_seed, hold_s=4.0)
    sim = simulate_run(nominal, "hydrostatic", ["A", "B"], meas)
    cmp = compare(sim.table, meas, ["A", "B"], "hydrostatic", sim.record.event, (),
                  sim.record, CompareOptions(), run="decay")
    problem = prepare("decay", "hydrostatic", sim.scenario, sim.table, meas, cmp)
    free_params = (g.free("hydrostatic.linear_damping.K_p", "hydrostatic",
                          "linear_damping.K_p", k_p),
                   g.free("hydrostatic.quadratic_damping.K_pp", "hydrostatic",
                          "quadratic_damping.K_pp", k_pp),
                   g.free("runs.decay.alignment.time_shift_s", None, "alignment.time_shift_s",
                          0.0, "decay"),
                   g.free("runs.decay.initial.roll_deg", None, "initial.roll_deg", 0.0,
                          "decay"))
    with SimulationPool([problem], workers) as pool:
        fit = identify([problem], free_params, pool, correlation_limit=0.999)
    return Case(fit, problem, assess([problem], fit.residuals), truth, free_params)
