"""``reconflab uncertainty``: Monte Carlo bands, MSE distributions and Sobol' indices of a
campaign's motion runs under the manifest's ``[uncertainty]`` distributions."""

from __future__ import annotations

import argparse
from pathlib import Path

from pipeline.core.errors import ManifestError, Origin, PipelineError, located
from pipeline.core.manifest import load_campaign
from pipeline.core.stages import MOTION_KINDS


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "uncertainty", help="parameter uncertainty and sensitivity of the motion runs",
        description="Sweep the parameters of MANIFEST's [uncertainty] table over every motion "
        "run (re-simulating from the run-matched set-up, batched through the compiled kernel) "
        "and write processed/<campaign>/uncertainty/: uncertainty.json (MSE distributions, "
        "coverage of the 90 %% bands, SALib Sobol' S1/ST with bootstrap intervals, Morris "
        "screening with more than ten parameters) and bands/<run>.parquet (5-95 %% and "
        "25-75 %% bands of every channel). Finished chunks are kept: a killed sweep resumes.",
    )
    p.add_argument("manifest", type=Path, help="the campaign manifest")
    p.add_argument("--samples", type=int, metavar="N",
                   help="Sobol' base sample size (default: uncertainty.samples)")
    p.add_argument("--engine", choices=("pool", "dask"),
                   help="local process pool (default) or a Dask cluster")
    p.add_argument("--scheduler", metavar="ADDR",
                   help="Dask scheduler address (default: uncertainty.scheduler, else "
                   "DASK_SCHEDULER_ADDRESS)")
    p.add_argument("--workers", type=int, metavar="N",
                   help="pool processes (default: all cores; 0: in this process)")
    p.add_argument("--processed", type=Path, default=Path("processed"),
                   help="the processed/ folder (default: processed)")
    p.add_argument("--out", type=Path, help="the document (default: "
                   "PROCESSED/<campaign>/uncertainty/uncertainty.json)")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import pandas as pd

    from pipeline.core.engine import scheduler_address
    from pipeline.core.io import Provenance, read_json, write_json, write_table
    from pipeline.core.layout import run_paths
    from pipeline.core.status import run_failure
    from pipeline.uncertainty.analysis import QUANTILES
    from pipeline.uncertainty.distributions import build_design
    from pipeline.uncertainty.layout import (
        bands_path,
        document_path,
        identification_path,
        uncertainty_dir,
    )
    from pipeline.uncertainty.setup import setup_run
    from pipeline.uncertainty.sweep import run_sweep, sweep_document

    campaign = load_campaign(args.manifest, {})  # a missing file is its run's failure
    config = campaign.uncertainty  # checked when loaded
    if config is None:
        raise ManifestError(args.manifest, "no [uncertainty] table; add one with "
                            "[uncertainty.parameters] (docs/formats.md)")
    if args.samples is not None and args.samples < 2:
        raise PipelineError(args.manifest, f"--samples must be at least 2, got {args.samples}")
    out = args.out or document_path(campaign, args.processed)
    if out.suffix != ".json":
        raise PipelineError(out, "the uncertainty document is JSON; name the output *.json")
    names = config.runs or tuple(n for n, r in campaign.runs.items()
                                 if r.kind in MOTION_KINDS)
    # a run whose build failed is listed on the campaign page; the sweep goes on without it
    names = tuple(n for n in names if run_failure(run_paths(
        campaign, campaign.run(n), args.processed).outputs()) is None)
    if not names:
        raise PipelineError(args.manifest, "uncertainty: no compared run to sweep (every "
                                           "motion run failed or there is none)")
    runs = [campaign.run(n) for n in names]
    setups = [setup_run(campaign, r, args.processed) for r in runs]
    fit_runs = sorted({v for r in runs for v in r.thrust_fits.values()})
    fit_docs = {f: read_json(run_paths(campaign, campaign.run(f), args.processed).need("fit"),
                             "thrust_fit")
                for f in fit_runs}
    ident_path = identification_path(campaign, args.processed)
    ident = read_json(ident_path, "identification") if ident_path.exists() else None
    design = build_design(config, [s.context for s in setups], fit_docs, ident,
                          args.manifest, ident_path)
    engine = args.engine or config.engine
    scheduler = scheduler_address(args.scheduler, config.scheduler) if engine == "dask" else None
    origins = {}
    if config.scheduler and not args.scheduler:
        origins["scheduler"] = Origin(args.manifest, "uncertainty.scheduler", config.scheduler)
    with located(args.manifest, origins):
        result = run_sweep(setups, design, config, samples=args.samples, engine=engine,
                           scheduler=scheduler, workers=args.workers,
                           store=uncertainty_dir(campaign, args.processed) / "chunks",
                           progress=not args.quiet)
    doc = sweep_document(result, config)
    inputs = [str(campaign.manifest), *dict.fromkeys(f for s in setups for f in s.inputs),
              *([str(ident_path)] if ident is not None else [])]
    params = {"samples": result.samples, "seed": config.seed, "engine": engine,
              "chunk": config.chunk, "bootstrap": config.bootstrap}
    for r in runs:
        rr = result.runs[r.name]
        t = rr.setup.target
        cols: dict[str, object] = {"t": t.plan.t_out}
        for c, name in enumerate(t.channels):
            for k, q in enumerate(QUANTILES):
                cols[f"{name}.q{round(q * 100):02d}"] = rr.bands.quantiles[k, c]
            cols[f"{name}.measured"] = t.measured[c]
        path = bands_path(campaign, r, args.processed)
        doc["runs"][r.name]["bands"] = str(path)
        write_table(path, pd.DataFrame(cols), Provenance("uncertainty", tuple(inputs), params),
                    metadata={"run": r.name, "time": "sim time, s (t - t_event of the "
                              "compared measured samples)", "frame": "model (NED)",
                              "quantiles": list(QUANTILES)})
    write_json(out, doc, Provenance("uncertainty", tuple(inputs), params),
               kind="uncertainty")
    return 0
