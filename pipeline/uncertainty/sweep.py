"""The sweep of a campaign: designs, tasks over every swept run, results per run.

One design (the unit factors of every distribution) drives all runs, so a parameter shared
by two runs takes the same draw in both. Each run's rows become chunks of simulations
(:class:`~pipeline.uncertainty.chunks.ChunkTask`) run by the engine; the results are put
back in row order and analysed (:mod:`pipeline.uncertainty.analysis`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.core.settings_uncertainty import UncertaintyConfig
from pipeline.uncertainty.analysis import (
    Bands,
    Indices,
    bands,
    distribution,
    morris_indices,
    sobol_indices,
)
from pipeline.uncertainty.batch import simulate_values
from pipeline.uncertainty.chunks import ChunkStore, ChunkTask, target_fingerprint, task_digest
from pipeline.uncertainty.distributions import Design, run_values
from pipeline.uncertainty.engine import Progress, run_tasks
from pipeline.uncertainty.outputs import band_rows, evaluate
from pipeline.uncertainty.sampling import MORRIS_LEVELS, Designs, designs
from pipeline.uncertainty.setup import RunSetup


@dataclass(frozen=True)
class RunResult:
    """One run's sweep.

    Attributes:
        setup: the run's set-up. names: the scalar outputs.
        nominal: (O,) outputs at the nominal parameters.
        sobol_outputs: (N (G + 2), O) outputs of the Sobol' rows.
        morris_outputs: (r (G + 1), O) of the Morris rows, or None.
        draws: (M, O) outputs of the independent draws (the bands' rows).
        bands: the prediction bands. indices: output -> Sobol' indices (None: no variance).
        morris: output -> Morris measures (None when not screened).
    """

    setup: RunSetup
    names: tuple[str, ...]
    nominal: np.ndarray
    sobol_outputs: np.ndarray
    morris_outputs: np.ndarray | None
    draws: np.ndarray
    bands: Bands
    indices: dict[str, Indices | None]
    morris: dict[str, dict[str, np.ndarray] | None] | None


@dataclass(frozen=True)
class SweepResult:
    """The campaign's sweep: the design, the rows simulated, each run's result."""

    design: Design
    designs: Designs
    runs: dict[str, RunResult]
    samples: int
    seed: int
    simulations: int


def _tasks(setup: RunSetup, design: Design, rows: np.ndarray, keep: np.ndarray,
           chunk: int) -> list[ChunkTask]:
    fp = target_fingerprint(setup.target)
    values = [run_values(design, setup.context, r) for r in rows]
    out = []
    for k, lo in enumerate(range(0, len(rows), chunk)):
        v = tuple(values[lo: lo + chunk])
        kp = tuple(bool(x) for x in keep[lo: lo + chunk])
        out.append(ChunkTask(task_digest(fp, v, kp), setup.target.run, k, setup.target, v, kp))
    return out


def run_sweep(setups: Sequence[RunSetup], design: Design, config: UncertaintyConfig, *,
              samples: int | None = None, engine: str | None = None,
              scheduler: str | None = None, workers: int | None = None,
              store: Path | None = None, progress: bool = True) -> SweepResult:
    """Simulate and analyse the sweep of every set-up run.

    Args:
        samples: Sobol' base sample size N (default: the config's).
        engine, scheduler, workers: see :func:`pipeline.uncertainty.engine.run_tasks`.
        store: the chunk folder (None: nothing stored, nothing resumed).
    """
    n = samples or config.samples
    problem = design.problem()
    ds = designs(problem, n, config.seed, config.morris_trajectories)
    rows = ds.rows
    n_sobol = len(ds.sobol)
    keep = np.zeros(len(rows), dtype=bool)
    keep[band_rows(n_sobol, ds.step)] = True
    per_run = {s.target.run: _tasks(s, design, rows, keep, config.chunk) for s in setups}
    tasks = [t for ts in per_run.values() for t in ts]
    chunk_store = None if store is None else ChunkStore(store)
    results = run_tasks(tasks, engine=engine or config.engine, workers=workers,
                        scheduler=scheduler, store=chunk_store,
                        progress=Progress(len(tasks), progress))
    if chunk_store is not None:
        chunk_store.prune(tasks)
    out: dict[str, RunResult] = {}
    pos = 0
    for s in setups:
        k = len(per_run[s.target.run])
        res = results[pos: pos + k]
        pos += k
        outputs = np.concatenate([r.outputs for r in res])
        series = np.concatenate([r.series for r in res])
        out[s.target.run] = analyse(s, design, ds, outputs, series, config)
    return SweepResult(design, ds, out, n, config.seed, len(rows) * len(setups))


def analyse(setup: RunSetup, design: Design, ds: Designs, outputs: np.ndarray,
            series: np.ndarray, config: UncertaintyConfig) -> RunResult:
    """One run's results from its outputs (row order) and kept channel series."""
    target = setup.target
    names = target.output_names()
    nominal, _ = evaluate(target, simulate_values(target.plan, [({}, {})]))
    n_sobol = len(ds.sobol)
    sob, mor = outputs[:n_sobol], outputs[n_sobol:] if ds.morris is not None else None
    draws = sob[band_rows(n_sobol, ds.step)]
    problem = design.problem()
    indices = {name: sobol_indices(problem, sob[:, j], config.bootstrap, config.seed)
               for j, name in enumerate(names) if not name.startswith("mse.") or
               name == "mse.primary"}
    morris = None
    if mor is not None and ds.morris is not None:
        morris = {name: morris_indices(problem, ds.morris, mor[:, j], config.bootstrap,
                                       config.seed, MORRIS_LEVELS)
                  for j, name in enumerate(names) if not name.startswith("mse.") or
                  name == "mse.primary"}
    return RunResult(setup, names, nominal[0], sob, mor, draws,
                     bands(series, target.measured), indices, morris)


def _by_group(design: Design, v: np.ndarray) -> dict[str, float]:
    return {g: float(x) for g, x in zip(design.labels, v, strict=True)}


def run_document(result: RunResult, design: Design) -> dict[str, Any]:
    """The JSON document of one run's sweep (docs/formats.md, "Uncertainty JSON")."""
    t = result.setup.target
    j = result.names.index("mse.primary")
    outputs = {}
    for i, name in enumerate(result.names):
        if name.startswith("mse.") and name != "mse.primary":
            continue
        col = result.draws[:, i]
        finite = col[np.isfinite(col)]
        outputs[name] = {"nominal": float(result.nominal[i]),
                         **(distribution(finite) if finite.size else {}),
                         "draws_without_value": int(col.size - finite.size)}
    sobol = {}
    for name, ind in result.indices.items():
        sobol[name] = None if ind is None else {
            "S1": _by_group(design, ind.S1), "S1_conf": _by_group(design, ind.S1_conf),
            "ST": _by_group(design, ind.ST), "ST_conf": _by_group(design, ind.ST_conf)}
    morris = None if result.morris is None else {
        name: None if m is None else {k: _by_group(design, v) for k, v in m.items()}
        for name, m in result.morris.items()}
    return {
        "run": t.run, "kind": t.kind, "bodies": list(t.bodies),
        "primary_unit": t.primary_unit, "primary_channels": list(t.primary),
        "mse_primary": {"nominal": float(result.nominal[j]),
                        "comparison": result.setup.comparison.mse.primary,
                        **distribution(result.draws[:, j].tolist()),
                        "draws": [float(x) for x in result.draws[:, j]]},
        "coverage_90": result.bands.coverage,
        "coverage_90_by_channel": {c: float(v) for c, v in zip(t.channels, result.bands.inside,
                                                              strict=True)},
        "outputs": outputs, "sobol": sobol, "morris": morris,
        "compared_samples": len(t.plan.t_out),
    }


def sweep_document(result: SweepResult, config: UncertaintyConfig) -> dict[str, Any]:
    """The campaign's uncertainty document."""
    d = result.design
    groups = []
    for g in d.groups:
        entry: dict[str, Any] = {"label": g.label, "kind": g.kind, "parameters": list(g.names),
                                 "factors": len(g.columns)}
        if g.spec is not None:
            entry.update({"nominal": float(g.mean[0]), **{k: getattr(g.spec, k) for k in
                          ("rel", "sd", "low", "high") if getattr(g.spec, k) is not None}})
        else:
            entry["mean"] = [float(x) for x in g.mean]
            assert g.chol is not None
            entry["covariance"] = (g.chol @ g.chol.T).tolist()
            if g.document is not None:
                entry["fit"] = g.document
        groups.append(entry)
    return {
        "samples": result.samples, "seed": result.seed,
        "sobol_rows": len(result.designs.sobol),
        "morris_rows": 0 if result.designs.morris is None else len(result.designs.morris),
        "band_draws": len(band_rows(len(result.designs.sobol), result.designs.step)),
        "simulations": result.simulations,
        "method": ("SALib Sobol' (Saltelli) design, scrambled, first-order and total "
                   "indices with bootstrap 95 % intervals; bands over the design's A and B "
                   "rows (independent draws); Morris screening with more than 10 groups"),
        "bootstrap": config.bootstrap, "groups": groups,
        "runs": {name: run_document(r, d) for name, r in result.runs.items()},
    }
