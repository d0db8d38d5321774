"""``reconflab identify``: fit the module parameters to a campaign's runs (make calls it)."""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import model
from pipeline.core.errors import CompareError, Origin, located
from pipeline.core.manifest import Campaign, load_campaign
from pipeline.core.settings_identify import IdentifySettings
from pipeline.core.settings_uncertainty import Shared, Stated


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "identify", help="fit module parameters to the campaign's runs, validate on held-out runs",
        description="Fit the free parameters of the manifest's [identify] table (or the "
        "defaults per run kind) to the run-matched simulations of the training runs at once "
        "(bounded least squares), with autocorrelation-corrected intervals, then repeat every "
        "training and validation run's simulation and comparison with the identified values. "
        "Writes processed/<campaign>/identify/: identification.json, vehicles/*.toml and "
        "RUN/sim.parquet, RUN/comparison.json (docs/identify.md).",
    )
    p.add_argument("manifest", type=Path, help="the campaign manifest")
    p.add_argument("--processed", default="processed", help="the processed folder")
    p.add_argument("--out", type=Path, help="identification.json (default: "
                   "PROCESSED/<campaign>/identify/identification.json)")
    p.add_argument("--workers", type=int, help="simulation processes (default: usable cores)")
    p.add_argument("--scheduler", metavar="ADDR",
                   help="simulate on the Dask cluster of this scheduler (default: "
                   "identify.scheduler; without either, the local processes)")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr (also under "
                   "make -s)")
    p.set_defaults(func=run)


def make_silent() -> bool:
    """Whether make runs with -s (its single-letter flags are MAKEFLAGS's first word)."""
    words = os.environ.get("MAKEFLAGS", "").split()
    first = words[0] if words else ""
    return bool(first) and not first.startswith("-") and "=" not in first and "s" in first


def sweep_parameters(campaign: Campaign) -> dict[str, Stated | Shared]:
    """``[uncertainty.parameters]`` of a campaign, name -> parsed distribution ({} without
    one; the table was checked when the manifest was loaded), for the held parameters'
    spreads (pipeline/identify/priors.py)."""
    config = campaign.uncertainty
    return {} if config is None else {p.name: p for p in config.parameters}


def run(args: argparse.Namespace) -> int:
    from pipeline.compare.result import write_comparison
    from pipeline.core.engine import open_engine
    from pipeline.core.io import Provenance, write_json, write_table, write_text
    from pipeline.identify.campaign import identify_campaign
    from pipeline.identify.document import identification_document
    from pipeline.identify.vehicles import identified_vehicle_text

    campaign = load_campaign(args.manifest, {})  # a missing file is its run's failure
    # checked when loaded; without an [identify] table, every default
    settings = campaign.identify or IdentifySettings(manifest=args.manifest)
    out = args.out or Path(args.processed) / campaign.root.name / "identify" / \
        "identification.json"
    if out.suffix != ".json":
        raise CompareError(out, "the identification is JSON; name the output *.json")
    quiet = args.quiet or make_silent()
    t0 = time.monotonic()

    def progress(text: str) -> None:
        if not quiet:
            print(f"identify {campaign.name}: {text}", file=sys.stderr, flush=True)

    scheduler = args.scheduler or settings.scheduler
    origins = {} if args.scheduler or not settings.scheduler else {
        "scheduler": Origin(args.manifest, "identify.scheduler", settings.scheduler)}
    with located(args.manifest, origins), open_engine(scheduler, args.workers) as engine:
        ident = identify_campaign(campaign, settings, args.processed, progress,
                                  sweep=sweep_parameters(campaign), engine=engine)
    base = out.parent
    params = {"manifest": str(args.manifest),
              "identify": None if campaign.identify is None else campaign.identify.table,
              "processed": args.processed}
    prov = Provenance("identify", ident.files, params)
    # identified vehicle files: every vehicle with a vehicle-wide free parameter
    vehicle_files: dict[str, str] = {}
    by_vehicle: dict[str, dict[str, float]] = {}
    for p, x in zip(ident.fit.parameters, ident.fit.x, strict=True):
        if p.run is None and p.vehicle is not None:
            by_vehicle.setdefault(p.vehicle, {})[p.path] = float(x)
    sources = {}
    for v in campaign.vehicles.values():
        sources[model.load_module(v.params).name] = v.params
    for vehicle, values in sorted(by_vehicle.items()):
        src = sources[vehicle]
        target = base / "vehicles" / f"{vehicle}.toml"
        text = identified_vehicle_text(src, model.load_module(src), values, target,
                                       f"Identified by `reconflab identify` from campaign "
                                       f"{campaign.name} ({len(ident.split.training)} training "
                                       f"runs); the values in identification.json.")
        write_text(target, text, Provenance("identify", (str(src), *ident.files), params))
        vehicle_files[vehicle] = str(target)
    for name, redone in ident.after.items():
        d = base / campaign.runs[name].slug
        meta = dict(redone.table.attrs.get("metadata", {}))
        meta.update(campaign=campaign.name, run=name, kind=campaign.runs[name].kind,
                    bodies=list(campaign.runs[name].bodies), identified=True,
                    run_simulation=redone.record.to_document())
        write_table(d / "sim.parquet", redone.table, prov, metadata=meta)
        write_comparison(d / "comparison.json", redone.comparison, prov)
    doc = identification_document(ident, vehicle_files, settings.correlation_limit)
    doc["campaign"] = campaign.name
    write_json(out, doc, prov, kind="identification")
    # times go to stderr only: the document is what two builds of the same inputs share
    progress(f"done in {time.monotonic() - t0:.1f} s (the fit {ident.fit.elapsed_s:.1f} s): "
             f"{out}")
    return 0
