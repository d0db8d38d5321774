"""``reconflab summarize``: the campaign's MSE table and thrust fits (called by make)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from pipeline.core.errors import CompareError, located
from pipeline.core.manifest import load_campaign


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "summarize", help="collect a campaign's comparisons and thrust fits into summary.json",
        description="Read processed/<campaign>/<run>/comparison.json of every hydrostatic and "
        "hydrodynamic run and thrust_fit.json of every thrust run, and write the campaign "
        "summary: the MSE table with runs as columns, mean and spread (like the paper's "
        "Table II, shown beside it), and the thrust fits (docs/formats.md). A run whose "
        "last build failed is listed with its stage and error instead.",
    )
    p.add_argument("manifest", type=Path, help="the campaign manifest")
    p.add_argument("--processed", type=Path, required=True, help="the processed/ folder")
    p.add_argument("--out", type=Path, required=True, help="summary.json")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from pipeline.compare.result import read_comparison
    from pipeline.compare.summary import check_fit, summarize
    from pipeline.core.io import Provenance, read_json, write_json
    from pipeline.core.layout import run_paths
    from pipeline.core.stages import MEASUREMENT, THRUST
    from pipeline.core.status import run_failure
    from pipeline.quality.document import check_quality

    if args.out.suffix != ".json":
        raise CompareError(args.out, "the summary is JSON; name the output *.json")
    campaign = load_campaign(args.manifest, {})
    runs: dict[str, dict[str, Any]] = {}
    comparisons: dict[str, Any] = {}
    fits: dict[str, Any] = {}
    inputs = [str(campaign.manifest)]
    for name, r in campaign.runs.items():
        outs = run_paths(campaign, r, args.processed)
        failure = run_failure(outs.outputs())
        if failure is not None:
            runs[name] = {"kind": r.kind, "slug": r.slug,
                          "failed": {"stage": failure.stage, "error": failure.error,
                                     "output": failure.output}}
            continue
        if r.kind == THRUST:
            fit = outs.need("fit")
            doc = read_json(fit, "thrust_fit")
            with located(fit):
                check_fit(doc)
            doc.setdefault("vehicle", r.vehicle)
            fits[name] = doc
            runs[name] = {"kind": r.kind, "slug": r.slug, "fit": fit, "vehicle": r.vehicle}
            inputs.append(fit)
        elif r.kind == MEASUREMENT:
            quality = outs.need("quality")
            with located(quality):
                check_quality(read_json(quality, "quality"))
            runs[name] = {"kind": r.kind, "slug": r.slug, "quality": quality}
            inputs.append(quality)
        else:
            comparison = outs.need("comparison")
            comparisons[name] = read_comparison(comparison)
            runs[name] = {"kind": r.kind, "slug": r.slug, "comparison": comparison}
            inputs.append(comparison)
    with located(campaign.manifest):
        doc = summarize(campaign.name, campaign.synthetic, runs, comparisons, fits)
    write_json(args.out, doc, Provenance("summary", tuple(inputs),
                                         {"processed": str(args.processed)}), kind="summary")
    return 0
