"""``reconflab filter`` (one table) and ``reconflab filter-run`` (a manifest run)."""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from pipeline.commands.quiet import filter_summary, say
from pipeline.core.errors import FilterError, Origin, located
from pipeline.core.manifest import FilterSettings, load_run_campaign
from pipeline.core.stages import THRUST

if TYPE_CHECKING:  # imported when the command runs (start-up time)
    import pandas as pd

    from pipeline.filter.filtering import FilterParams


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "filter", help="filter a pose or load-cell table (Butterworth + mean filter)",
        description="Resample a pose or load-cell table to a uniform time base, bridge short "
        "gaps, split at long ones, and apply the zero-phase Butterworth low-pass (second-order "
        "sections) and the moving mean (paper sec. VI-C). Defaults are the manifest's [filter] "
        "defaults for the stream (docs/formats.md).",
    )
    p.add_argument("input", type=Path, metavar="IN", help="the table (.parquet or .csv)")
    p.add_argument("--out", type=Path, required=True, help="OUT.parquet or OUT.csv")
    p.add_argument("--stream", choices=("mocap", "loadcell"),
                   help="default: loadcell when the table has cell_ columns, else mocap")
    p.add_argument("--cutoff-hz", "--cutoff", dest="cutoff", type=float, metavar="HZ",
                   help="Butterworth cutoff, Hz")
    p.add_argument("--order", type=int, help="Butterworth order (default 6)")
    p.add_argument("--mean-window-s", dest="mean_window_s", type=float, metavar="S",
                   help="moving-mean window of a load-cell stream, s (default 2.5: the "
                        "paper's 500 samples at 200 Hz); in samples: the window times the "
                        "stream's rate")
    p.add_argument("--mean-window", type=int, metavar="N",
                   help="moving-mean window, samples (motion capture; for a load-cell stream "
                        "the old spelling of --mean-window-s, counted in samples)")
    p.add_argument("--max-gap-s", "--max-gap", dest="max_gap", type=float, metavar="S",
                   help="longest gap interpolated, s (> 0)")
    p.add_argument("--resample-hz", "--resample", dest="resample", type=float, metavar="HZ",
                   help="output rate, Hz (default nominal)")
    p.add_argument("--edge", choices=("report", "trim"),
                   help="edge transients: report the settled interval (default) or trim them")
    p.add_argument("--quiet", action="store_true",
                   help="no summary line on success (also under make -s)")
    p.set_defaults(func=run_filter)
    r = sub.add_parser(
        "filter-run", help="filter one stream of a manifest run (called by make)",
        description="Filter the mocap or loadcell table of RUN with the run's [filter] "
        "settings from MANIFEST.",
    )
    r.add_argument("manifest", type=Path, help="the campaign manifest")
    r.add_argument("run", help="the run name")
    r.add_argument("--stream", choices=("mocap", "loadcell"), required=True)
    r.add_argument("--in", dest="input", type=Path, required=True, help="the ingested table")
    r.add_argument("--out", type=Path, required=True, help="the filtered table")
    r.add_argument("--quiet", action="store_true",
                   help="no summary line on success (also under make -s)")
    r.set_defaults(func=run_filter_run)


OPTIONS = {"cutoff_hz": "--cutoff-hz", "order": "--order", "mean_window": "--mean-window",
           "mean_window_s": "--mean-window-s", "max_gap_s": "--max-gap-s",
           "resample_hz": "--resample-hz", "edge": "--edge"}


def _option_origins(args: argparse.Namespace) -> dict:
    """The filter settings given as options, as Origins on the input file (``--cutoff-hz =
    200.0``), so that an error names the option."""
    given = {"cutoff_hz": args.cutoff, "order": args.order, "mean_window": args.mean_window,
             "mean_window_s": args.mean_window_s, "max_gap_s": args.max_gap,
             "resample_hz": args.resample, "edge": args.edge}
    return {k: Origin(args.input, OPTIONS[k], v) for k, v in given.items() if v is not None}


def _write(out: Path, table: pd.DataFrame, inputs: tuple[str, ...], params: FilterParams,
           extra: dict[str, Any],
           quiet: bool = False) -> None:
    from pipeline.core.io import Provenance, write_table

    meta = table.attrs.get("metadata", {}) or {}
    # the parameters as applied (a window in seconds resolved to samples at the stream's rate)
    applied = meta.get("filter", {}).get("parameters")
    write_table(out, table, Provenance("filter", inputs, {**extra, **(applied or
                                                                      params.as_dict())}),
                metadata=meta)
    say(filter_summary(out, table, meta.get("filter", {}), meta), quiet)


def run_filter(args: argparse.Namespace) -> int:
    from pipeline.core.io import check_out, read_table
    from pipeline.filter.filtering import FilterParams, filter_table, guess_stream

    check_out(args.out, [args.input])
    table = read_table(args.input)
    stream = args.stream or guess_stream(table)
    with located(args.input, _option_origins(args)):
        if args.mean_window is not None and args.mean_window_s is not None:
            raise FilterError(None, "give the window once: --mean-window-s (s) or the old "
                                    "--mean-window (samples)", key="mean_window_s")
        if args.mean_window_s is not None and stream != "loadcell":
            raise FilterError(None, "applies to load-cell streams; give motion capture's "
                                    "window in samples with --mean-window",
                              key="mean_window_s")
        params = FilterParams.from_settings(
            FilterSettings(), stream, cutoff_hz=args.cutoff, order=args.order,
            mean_window=args.mean_window, mean_window_s=args.mean_window_s,
            max_gap_s=args.max_gap, resample_hz=args.resample, edge=args.edge,
            cutoff_origin="default" if args.cutoff is None else "run")
        if args.mean_window is not None and stream == "loadcell":  # samples, as given
            params = replace(params, mean_window_s=None)
        out = filter_table(table, params)
    _write(args.out, out, (str(args.input),), params, {}, args.quiet)
    return 0


def run_filter_run(args: argparse.Namespace) -> int:
    from pipeline.core.io import check_out, read_table
    from pipeline.filter.filtering import FilterParams, filter_table, param_origins

    campaign, run = load_run_campaign(args.manifest, args.run)
    check_out(args.out, [args.input, campaign.manifest, *run.files])
    want = "loadcell" if run.kind == THRUST else "mocap"
    if args.stream != want:
        raise FilterError(campaign.manifest, f"runs.{run.name}: a {run.kind} run has a "
                                             f"{want} stream, not {args.stream}")
    table = read_table(args.input)
    origins = param_origins(campaign.origins(run.name, "filter"), args.stream)
    own = origins.get("cutoff_hz")  # who set it: what a body too slow for it gets
    scope = "default" if own is None else "run" if own.key.startswith("runs.") else "campaign"
    with located(args.input, origins):
        params = FilterParams.from_settings(run.filter, args.stream, cutoff_origin=scope)
        out = filter_table(table, params)
    _write(args.out, out, (str(args.input), str(campaign.manifest)), params,
           {"run": run.name}, args.quiet)
    return 0
