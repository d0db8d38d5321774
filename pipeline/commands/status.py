"""``reconflab status``: the runs whose last build failed (make's last step)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "status", help="list the runs whose last build failed; exit 2 while any did",
        description="Read the status records that the run stages leave under "
        "processed/<campaign>/<run>/.status/ and print one line per failed run: the "
        "campaign, the run, the stage that failed and its error. Exit status 0 when every "
        "run of every MANIFEST built, 2 otherwise (make runs this last, so that its exit "
        "status says a run failed while the rest of the campaign was still built).",
    )
    p.add_argument("manifests", type=Path, nargs="+", metavar="MANIFEST",
                   help="campaign manifests (raw/<campaign>/campaign.toml)")
    p.add_argument("--processed", type=Path, default=Path("processed"),
                   help="the processed/ folder (default: processed)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from pipeline.core.errors import PipelineError
    from pipeline.core.layout import campaign_paths
    from pipeline.core.manifest import load_campaign, run_slug
    from pipeline.core.status import campaign_failures, run_failure

    failed = 0
    for manifest in args.manifests:
        folder = manifest.resolve().parent.name
        if run_slug(folder) != folder:  # `reconflab rules` refuses it (make-unsafe name)
            print(f"failed: {manifest}: the campaign folder {folder!r} needs a name of "
                  "letters, digits, '_', '.' and '-'", file=sys.stderr)
            failed += 1
            continue
        try:
            campaign = load_campaign(manifest, {})
        except PipelineError as err:
            print(f"failed: {manifest}: {err.path or manifest}: {err.message}", file=sys.stderr)
            failed += 1
            continue
        paths = campaign_paths(campaign, args.processed)
        for stage, record in campaign_failures(paths).items():
            print(f"failed: {campaign.root.name} ({stage}): {record.error}", file=sys.stderr)
            failed += 1
        for name, run_paths in paths.runs.items():
            st = run_failure(run_paths.outputs())
            if st is not None:
                print(f"failed: {campaign.root.name}/{name} ({st.stage}): {st.error}",
                      file=sys.stderr)
                failed += 1
    if failed:
        print(f"{failed} run(s) failed; the campaign pages list them", file=sys.stderr)
    return 2 if failed else 0
