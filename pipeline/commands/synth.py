"""``reconflab synth``: generate the synthetic demo campaign (raw/demo)."""

from __future__ import annotations

import argparse
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "synth", help="generate a synthetic demo campaign whose truth is known",
        description="Write CAMPAIGN_DIR as the paper's lab would have recorded it: free-decay "
        "runs (ROS1 bags), thruster-step runs (ROS2 bags, mcap and sqlite3), load-cell logs "
        "(CSV), campaign.toml, the model's vehicle and scenario files, truth.toml (the "
        "truth; no computation reads it, the manifest's truth key shows it beside the "
        "identified estimates) and README.md. The folder is written atomically; "
        "the same seed gives byte-identical files.",
    )
    p.add_argument("campaign_dir", type=Path, metavar="CAMPAIGN_DIR",
                   help="the campaign folder to create, e.g. raw/demo")
    p.add_argument("--seed", type=int, default=1, help="random seed (default: %(default)s)")
    p.add_argument("--small", action="store_true",
                   help="a reduced campaign with the same structure (for quick trials)")
    p.add_argument("--force", action="store_true",
                   help="replace CAMPAIGN_DIR if it exists and is not empty")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from pipeline.synth import SynthConfig, generate_campaign

    config = SynthConfig.small() if args.small else SynthConfig()
    result = generate_campaign(args.campaign_dir, args.seed, config=config, force=args.force)
    print(f"{result.path}: {len(result.files)} files, {result.size_bytes / 1e6:.1f} MB "
          f"(synthetic, seed {result.seed})")
    return 0
