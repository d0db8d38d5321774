"""``reconflab quality-run``: the data quality of a run's tracked bodies (make calls it)."""

from __future__ import annotations

import argparse
from pathlib import Path

from pipeline.core.errors import PipelineError, located
from pipeline.core.manifest import load_run_campaign
from pipeline.core.stages import THRUST


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "quality-run", help="data quality of a run's tracking: rate, jitter, lost, gaps, noise",
        description="From the ingested and the filtered pose table of RUN, write per body the "
        "sample rate and its jitter, the lost intervals, the gaps the filter bridged or split, "
        "the noise floor of the stillest stretch and the extent of the motion "
        "(docs/formats.md, Data quality).",
    )
    p.add_argument("manifest", type=Path, help="the campaign manifest")
    p.add_argument("run", help="the run name")
    p.add_argument("--raw", type=Path, required=True, help="the ingested mocap.parquet")
    p.add_argument("--filtered", type=Path, required=True, help="mocap_filtered.parquet")
    p.add_argument("--out", type=Path, required=True, help="quality.json")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from pipeline.core.io import Provenance, read_table, write_json
    from pipeline.quality.document import run_quality

    if args.out.suffix != ".json":
        raise PipelineError(args.out, "the data-quality document is JSON; name it *.json")
    for p in (args.raw, args.filtered, args.manifest):
        if p.exists() and p.resolve() == args.out.resolve():
            raise PipelineError(args.out, "the output would overwrite an input; choose "
                                          "another --out")
    campaign, r = load_run_campaign(args.manifest, args.run)
    if r.kind == THRUST:
        raise PipelineError(campaign.manifest, f"run {r.name!r} is a thrust run; its data "
                                               "quality is its thrust fit's plateau table")
    raw = read_table(args.raw)
    filtered = read_table(args.filtered)
    with located(args.filtered):
        doc = run_quality(raw, filtered, list(r.bodies), r.name)
    write_json(args.out, doc, Provenance("quality", (str(args.manifest), str(args.raw),
                                                     str(args.filtered)), {"run": r.name}),
               kind="quality")
    return 0
