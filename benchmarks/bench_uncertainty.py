"""Simulations per second of an uncertainty sweep: the one-at-a-time path (the baseline:
``model.simulate`` of ``scenario_with``, LSODA at the scenario's tolerances, what a sweep
costs without the batch kernel) against the batched kernel on one core, the local process
pool (all cores) and a Dask LocalCluster with 1 and 2 workers (processes, 127.0.0.1).

Free decays of the packaged hydrostatic scenario, 40 s at 50 Hz, released from 30 deg of
roll, with +-30 % roll damping and a normal restoring arm. Prints a table and writes
benchmarks/results/bench_uncertainty.json.

    .venv/bin/python benchmarks/bench_uncertainty.py [--sims 1000] [--baseline-sims 40]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests" / "uncertainty"))

from unc_helpers import config, design_for, free_decay  # noqa: E402

import model  # noqa: E402
from model.parameters import scenario_with  # noqa: E402
from model.simulation import sample_times  # noqa: E402
from pipeline.core.settings_uncertainty import Stated  # noqa: E402
from pipeline.uncertainty.batch import plan_sweep, simulate_values  # noqa: E402
from pipeline.uncertainty.chunks import ChunkTask  # noqa: E402
from pipeline.uncertainty.distributions import run_values  # noqa: E402
from pipeline.uncertainty.engine import run_tasks  # noqa: E402
from pipeline.uncertainty.outputs import RunTarget  # noqa: E402


def states_only(task: ChunkTask):
    """A chunk's simulations alone (what the kernel costs; no metrics)."""
    from pipeline.uncertainty.chunks import ChunkResult

    y = simulate_values(task.target.plan, list(task.values))
    return ChunkResult(y[:, -1, :], np.empty((0, 1, 1)))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sims", type=int, default=1000)
    ap.add_argument("--baseline-sims", type=int, default=40)
    ap.add_argument("--chunk", type=int, default=50)
    args = ap.parse_args()
    sc = replace(free_decay(40.0, 50.0), duration=40.0)
    cfg = config(Stated("hydrostatic.linear_damping.K_p", "uniform", rel=0.3),
                 Stated("hydrostatic.r_b.z", "normal", sd=0.001))
    ctx, design = design_for(cfg, sc)
    rows = np.random.default_rng(1).random((args.sims, len(design.factors)))
    values = [run_values(design, ctx, r) for r in rows]
    t = sample_times(40.0, 50.0)
    plan = plan_sweep(sc, t)
    target = RunTarget("bench", "hydrostatic", tuple(sc.modules), plan, np.zeros((0, len(t))),
                       (), "rad^2")
    tasks = [ChunkTask(str(k), "bench", k, target, tuple(values[lo: lo + args.chunk]),
                       (False,) * len(values[lo: lo + args.chunk]))
             for k, lo in enumerate(range(0, len(values), args.chunk))]
    simulate_values(plan, values[:2])  # compile / load the cached kernel
    results: dict[str, dict[str, float]] = {}

    def record(name: str, n: int, seconds: float) -> None:
        results[name] = {"simulations": n, "seconds": seconds, "sims_per_s": n / seconds}
        print(f"{name:34s} {n:6d} sims {seconds:8.2f} s {n / seconds:9.1f} sims/s", flush=True)

    t0 = time.perf_counter()
    for v in values[: args.baseline_sims]:
        model.simulate(scenario_with(sc, v[0], v[1]))
    record("baseline: one at a time (LSODA)", args.baseline_sims, time.perf_counter() - t0)
    t0 = time.perf_counter()
    run_tasks(tasks, workers=0, work=states_only)
    record("batched kernel, one core", args.sims, time.perf_counter() - t0)
    t0 = time.perf_counter()
    run_tasks(tasks, engine="pool", work=states_only)
    record(f"batched, local pool ({os.cpu_count()} procs)", args.sims,
           time.perf_counter() - t0)
    from distributed import LocalCluster

    for n in (1, 2):
        with LocalCluster(n_workers=n, threads_per_worker=1, host="127.0.0.1",
                          dashboard_address=None) as cluster:
            run_tasks(tasks[:n], engine="dask", scheduler=cluster.scheduler_address,
                      work=states_only)  # warm the workers (kernel load)
            t0 = time.perf_counter()
            run_tasks(tasks, engine="dask", scheduler=cluster.scheduler_address,
                      work=states_only)
            record(f"batched, Dask LocalCluster {n} worker(s)", args.sims,
                   time.perf_counter() - t0)
    base = results["baseline: one at a time (LSODA)"]["sims_per_s"]
    print("\nratio to the baseline (sims/s):")
    for name, r in results.items():
        print(f"  {name:34s} {r['sims_per_s'] / base:7.1f}x")
    print(f"load average: {os.getloadavg()}")
    out = ROOT / "benchmarks" / "results" / "bench_uncertainty.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"results": results, "load_average": os.getloadavg(),
                               "sims": args.sims}, indent=2))


if __name__ == "__main__":
    main()
