"""The fitted parameters' reported intervals, assembled at the solution (docs/identify.md,
"Intervals"):

1. the HAC sandwich and each parameter's Satterthwaite degrees of freedom
   (:mod:`pipeline.identify.sandwich`);
2. the held parameters' spreads propagated through the fitted values' sensitivity to them
   (:mod:`pipeline.identify.priors`), one more Jacobian over the held parameters that move a
   run;
3. the runs as clusters: per-run estimates of each shared parameter, Cochran's Q and I^2, and
   a Hartung-Knapp random-effects interval where the runs disagree
   (:mod:`pipeline.identify.clusters`; the covariance's row and column of such a parameter
   are scaled to its wider sd, its correlations kept);
4. profile-likelihood intervals where the estimate is near a bound or the cost is not
   quadratic (:mod:`pipeline.identify.profile`), their half-widths scaled by the ratio of the
   final sd to the data's (held spreads and between-run spread);
5. otherwise ``estimate +- t_{0.975, nu} sd``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import stats

from pipeline.identify.clusters import Heterogeneity, RunEstimate, heterogeneity, run_step
from pipeline.identify.priors import HeldSpread, held_covariance, held_spread
from pipeline.identify.profile import (
    GRID,
    Profile,
    direction,
    nonquadratic,
    path,
    profile_interval,
)
from pipeline.identify.sandwich import DOF_MAX, RunScore, hac_sandwich

#: interval methods, as the document names them
SANDWICH, RANDOM_EFFECTS, PROFILE = "sandwich-t", "random-effects-hk", "profile"


@dataclass(frozen=True)
class ParameterInterval:
    """One fitted parameter's reported interval.

    Attributes:
        sd: its total sd (data, held spreads, between-run spread), its unit.
        conditional_sd: the sd given the held values (the HAC sandwich's).
        held_sd: the held spreads' share, ``sqrt((G Sigma_h G^T)_jj)``.
        dof: the degrees of freedom of its quantile. quantile: t_{0.975, dof}.
        lower, upper: the 95 % interval. method: :data:`SANDWICH`, :data:`RANDOM_EFFECTS`
            or :data:`PROFILE`.
    """

    sd: float
    conditional_sd: float
    held_sd: float
    dof: float
    quantile: float
    lower: float
    upper: float
    method: str


@dataclass(frozen=True)
class Intervals:
    """Every fitted parameter's interval and what it rests on.

    Attributes:
        parameters: fitted order. matrix: the final covariance (fitted order).
        conditional: the HAC sandwich (given the held values).
        runs: per training run, its score's bandwidth and degrees of freedom.
        held: the held parameters' spreads (those that move a training run).
        sensitivity: ``G = dx_fitted / dtheta_held`` (fitted x held).
        heterogeneity: per shared parameter estimated by two or more runs.
        profiles: the profiled parameters. tested: how many were tested for non-quadratic.
    """

    parameters: tuple[ParameterInterval, ...]
    matrix: np.ndarray
    conditional: np.ndarray
    runs: tuple[RunScore, ...]
    held: tuple[HeldSpread, ...]
    sensitivity: np.ndarray
    heterogeneity: tuple[Heterogeneity, ...]
    profiles: tuple[Profile, ...]
    tested: int


def _scaled(C: np.ndarray, k: int, f: float) -> np.ndarray:
    out = C.copy()
    out[k, :] *= f
    out[:, k] *= f
    return out


def compute_intervals(obj: Any, z: np.ndarray, jacs: Sequence[np.ndarray],
                      held: Sequence[tuple[int, HeldSpread]],
                      held_jacobians: Callable[[Sequence[int]], list[np.ndarray]],
                      profile_test: bool = True) -> Intervals:
    """The intervals at the solution ``z`` (``obj``: the fit's
    :class:`~pipeline.identify.fit.Objective`, ``jacs`` its run Jacobians at ``z``;
    ``held``: (parameter index, spread) of the held parameters that move a training run;
    ``held_jacobians``: their per-run Jacobians)."""
    params, active = obj.params, obj.active
    problems = obj.problems
    residuals = obj.runs(z)
    P = obj.prior_jacobian()
    hac = hac_sandwich([(pr.run, J, e, len(pr.channels), len(m)) for pr, J, e, m
                        in zip(problems, jacs, residuals, obj.moves, strict=True)], P)
    p = len(active)
    # the held spreads
    spreads = tuple(h for _, h in held)
    G = np.zeros((p, len(held)))
    held_cov = np.zeros((p, p))
    if held:
        Jh = held_jacobians([j for j, _ in held])
        JtJh = sum((J.T @ H for J, H in zip(jacs, Jh, strict=True)), np.zeros((p, len(held))))
        G, held_cov = held_covariance(hac.A_inv, JtJh, np.array([h.sd for h in spreads]))
    C = hac.matrix + held_cov
    dof = hac.dof(np.diag(held_cov))
    method = [SANDWICH] * p
    # the runs as clusters
    prior_values = obj.prior_rows(z)
    prior_cols = [active.index(j) for j in obj.priors]
    steps = []
    for i, pr in enumerate(problems):
        cols = [active.index(j) for j in obj.moves[i]]
        rows = [r for r, c in enumerate(prior_cols) if c in cols]
        d, cov = run_step(jacs[i], residuals[i], P[rows][:, :], prior_values[rows],
                          hac.runs[i].S, cols)
        steps.append((pr.run, cols, d, cov))
    het = []
    for k, j in enumerate(active):
        if params[j].run is not None:
            continue
        ests = [RunEstimate(run, float(z[k] + d[cols.index(k)]),
                            float(np.sqrt(max(cov[cols.index(k), cols.index(k)], 0.0))))
                for run, cols, d, cov in steps if k in cols]
        h = heterogeneity(k, ests)
        if h is None:
            continue
        het.append(h)
        if h.heterogeneous:
            sd_now = float(np.sqrt(C[k, k]))
            if h.hk_sd > sd_now > 0:
                C = _scaled(C, k, h.hk_sd / sd_now)
            dof[k] = h.dof
            method[k] = RANDOM_EFFECTS
    sd = np.sqrt(np.clip(np.diag(C), 0.0, None))
    t = stats.t.ppf(0.975, np.minimum(dof, DOF_MAX))
    lower, upper = z - t * sd, z + t * sd
    # profiles
    lo = np.array([params[j].bounds[0] for j in active])
    hi = np.array([params[j].bounds[1] for j in active])
    data_sd = np.sqrt(np.clip(np.diag(hac.matrix), 0.0, None))
    # "negligible" in the curvature's sd: the sandwich's can be many times larger (model
    # error), and a path that leaves such a parameter behind climbs the cost far too fast
    curv_sd = np.sqrt(np.clip(np.diag(hac.A_inv), 0.0, None))
    dirs = {k: direction(hac.A_inv, k, curv_sd, GRID[-1] * t[k] * data_sd[k])
            for k in range(p) if data_sd[k] > 0}
    cost_of = _delta_cost(obj, z, residuals, prior_values)
    reasons = {k: "near a bound" for k in dirs
               if min(z[k] - lo[k], hi[k] - z[k]) < t[k] * data_sd[k]}
    tested = [k for k in dirs if k not in reasons and profile_test and
              params[active[k]].run is None]
    if tested:
        pts = [path(z, dirs[k], s * t[k] * data_sd[k], lo, hi) for k in tested for s in (-1, 1)]
        dc = cost_of(pts)
        for n, k in enumerate(tested):
            cal = hac.A_inv[k, k] / hac.matrix[k, k]
            Dm, Dp = 2.0 * dc[2 * n] * cal, 2.0 * dc[2 * n + 1] * cal
            if nonquadratic(Dm, Dp, float(t[k])):
                reasons[k] = (f"cost not quadratic (calibrated cost at -+t sd: "
                              f"{Dm / t[k] ** 2:.2f}, {Dp / t[k] ** 2:.2f} of t^2)")
    profiles = []
    for k, why in sorted(reasons.items()):
        pf = profile_interval(k, why, z, dirs[k], float(data_sd[k]), float(t[k]), lo, hi,
                              float(hac.A_inv[k, k] / hac.matrix[k, k]), cost_of)
        f = sd[k] / data_sd[k] if data_sd[k] > 0 else 1.0
        lower[k] = max(lo[k], z[k] - f * (z[k] - pf.lower))
        upper[k] = min(hi[k], z[k] + f * (pf.upper - z[k]))
        method[k] = PROFILE
        profiles.append(pf)
    held_sd = np.sqrt(np.clip(np.diag(held_cov), 0.0, None))
    out = tuple(ParameterInterval(float(sd[k]), float(data_sd[k]), float(held_sd[k]),
                                  float(dof[k]), float(t[k]), float(lower[k]),
                                  float(upper[k]), method[k]) for k in range(p))
    return Intervals(out, 0.5 * (C + C.T), hac.matrix, hac.runs, spreads, G, tuple(het),
                     tuple(profiles), len(tested))


def _delta_cost(obj: Any, z: np.ndarray, residuals: Sequence[np.ndarray],
                prior_values: np.ndarray) -> Callable[[list[np.ndarray]], list[float]]:
    """cost(point) - cost(z) for a batch of points (fitted order), simulating only the runs a
    point moves, all in one pool call."""
    base_prior = float(prior_values @ prior_values)

    def run(points: list[np.ndarray]) -> list[float]:
        tasks, where = [], []
        for n, q in enumerate(points):
            changed = {obj.active[k] for k in np.flatnonzero(q != z)}
            x = obj.full(q)
            for i, moves in enumerate(obj.moves):
                if changed & set(moves):
                    tasks.append(obj._task(i, x))
                    where.append((n, i))
        out = [0.0] * len(points)
        for (n, i), rs in zip(where, obj.pool.evaluate(tasks), strict=True):
            e = rs[0]
            out[n] += 0.5 * float(e @ e - residuals[i] @ residuals[i])
        for n, q in enumerate(points):
            pr = obj.prior_rows(q)
            out[n] += 0.5 * (float(pr @ pr) - base_prior)
        return out

    return run


def held_spreads_of(params: Sequence[Any], x: np.ndarray, held: Mapping[int, str],
                    moves: Callable[[int], bool], sweep: Mapping[str, Any]
                    ) -> list[tuple[int, HeldSpread]]:
    """(index, spread) of the held parameters that move a training run
    (:func:`pipeline.identify.priors.held_spread`)."""
    return [(j, held_spread(params[j].name, float(x[j]), params[j].nominal, params[j].bounds,
                            params[j].prior, sweep))
            for j in sorted(held) if moves(j)]
