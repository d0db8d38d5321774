"""``reconflab inspect FILE``: what a raw file holds, and the options that read it."""

from __future__ import annotations

import argparse
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "inspect", help="list the topics or bodies of a bag, an export or a CSV",
        description="List what a raw file holds before ingesting it: a bag's topics (type, "
        "count, rate, span), an export's bodies (QTM, Motive, Vicon, TUM, EuRoC: samples, "
        "valid, lost, held, rate, span) or a CSV's columns, then the --body options and "
        "the manifest lines (TOML) that read them (docs/formats.md).",
    )
    p.add_argument("file", type=Path, help="the raw file (or ROS2 bag folder)")
    p.add_argument("--format", dest="mocap_format", metavar="FORMAT", default=None,
                   help="the file's format (as for `ingest mocap --format`); default: by "
                   "its suffix and first line")
    p.set_defaults(func=run_inspect)


def run_inspect(args: argparse.Namespace) -> int:
    from pipeline.ingest.inspect import inspect_file

    result = inspect_file(args.file, args.mocap_format)
    print("\n".join(result.lines()))
    return 0
