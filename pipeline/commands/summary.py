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
    from pipeline.core.layout import run_outputs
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
        outs = run_outputs(campaign, r, str(args.processed))
        failure = run_failure(outs.values())
        if failure is not None:
            runs[name] = {"kind": r.kind, "slug": r.slug,
                          "failed": {"stage": failure.stage, "error": failure.error,
                                     "output": failure.output}}
            continue
        if r.kind == "thrust":
            doc = read_json(outs["fit"], "thrust_fit")
            with located(outs["fit"]):
                check_fit(doc)
            doc.setdefault("vehicle", r.vehicle)
            fits[name] = doc
            runs[name] = {"kind": r.kind, "slug": r.slug, "fit": outs["fit"],
                          "vehicle": r.vehicle}
            inputs.append(outs["fit"])
        elif r.kind == "measurement":
            with located(outs["quality"]):
                check_quality(read_json(outs["quality"], "quality"))
            runs[name] = {"kind": r.kind, "slug": r.slug, "quality": outs["quality"]}
            inputs.append(outs["quality"])
        else:
            comparisons[name] = read_comparison(outs["comparison"])
            runs[name] = {"kind": r.kind, "slug": r.slug, "comparison": outs["comparison"]}
            inputs.append(outs["comparison"])
    with located(campaign.manifest):
        doc = summarize(campaign.name, campaign.synthetic, runs, comparisons, fits)
    write_json(args.out, doc, Provenance("summary", tuple(inputs),
                                         {"processed": str(args.processed)}), kind="summary")
    return 0
