"""``reconflab rules``: write the per-run make rules for every campaign under raw/."""

from __future__ import annotations

import argparse
from pathlib import Path

from pipeline.core.errors import ManifestError


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "rules", help="generate the per-run make rules from raw/<campaign>/campaign.toml",
        description="Write the make rules of every campaign (one per folder of RAW holding a "
        "campaign.toml) to OUT, and the settings stamps the rules depend on "
        "(PROCESSED/<campaign>/<run>/.settings/<stage>.json, rewritten only when the manifest "
        "values they hold change). The Makefile includes OUT and regenerates it when the "
        "manifests change. A manifest that cannot be parsed, or names a missing file, is an "
        "error, unless --keep-going.",
    )
    p.add_argument("raw", type=Path, help="the raw/ folder")
    p.add_argument("--out", type=Path, required=True, help="the makefile to write (.mk)")
    p.add_argument("--processed", default="processed",
                   help="processed/ folder (default: %(default)s)")
    p.add_argument("--reports", default="reports", help="reports/ folder (default: %(default)s)")
    p.add_argument("--root", type=Path, default=Path("."), help="project root (default: .)")
    p.add_argument("--keep-going", action="store_true",
                   help="rules for broken campaigns too (the Makefile's way): a manifest that "
                   "cannot be parsed gets a campaign-NAME target that fails with its error, a "
                   "missing file a rule that fails naming the key that names it")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from pipeline.core.io import write_text
    from pipeline.rules import makerules

    if not args.raw.is_dir():
        raise ManifestError(args.raw, "raw folder not found")
    rules = makerules.render_rules(makerules.campaign_manifests(args.raw), args.root.resolve(),
                                   args.processed, args.reports, keep_going=args.keep_going)
    makerules.write_stamps(rules.stamps)
    write_text(args.out, rules.text)
    return 0
