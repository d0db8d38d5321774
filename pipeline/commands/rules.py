"""``reconflab rules``: write the per-run make rules for every campaign under raw/."""

from __future__ import annotations

import argparse
from pathlib import Path

from pipeline.core.errors import ManifestError


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "rules", help="generate the per-run make rules from raw/<campaign>/campaign.toml",
        description="Write the make rules of every campaign (one per folder of RAW holding a "
        "campaign.toml) to OUT. The Makefile includes OUT and regenerates it when a "
        "manifest changes.",
    )
    p.add_argument("raw", type=Path, help="the raw/ folder")
    p.add_argument("--out", type=Path, required=True, help="the makefile to write (.mk)")
    p.add_argument("--processed", default="processed",
                   help="processed/ folder (default: %(default)s)")
    p.add_argument("--reports", default="reports", help="reports/ folder (default: %(default)s)")
    p.add_argument("--root", type=Path, default=Path("."), help="project root (default: .)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from pipeline.core.io import write_text
    from pipeline.core.manifest import MANIFEST_NAME, load_campaign
    from pipeline.rules.makerules import render_rules

    if not args.raw.is_dir():
        raise ManifestError(args.raw, "raw folder not found")
    manifests = sorted(args.raw.glob(f"*/{MANIFEST_NAME}"))
    campaigns = [load_campaign(m) for m in manifests]
    write_text(args.out, render_rules(campaigns, args.root.resolve(), args.processed, args.reports))
    return 0
