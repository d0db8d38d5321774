"""``reconflab ingest mocap|loadcell`` (one file) and ``reconflab ingest-run`` (a manifest run)."""

from __future__ import annotations

import argparse
from dataclasses import asdict, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from pipeline.commands.quiet import ingest_summary, say
from pipeline.core.command import COMMAND_UNITS
from pipeline.core.errors import IngestError, ManifestError
from pipeline.core.forceunits import force_unit_from_name
from pipeline.core.manifest import (
    CELL_UNITS,
    FROZEN_POLICIES,
    LoadCellCalibration,
    load_run_campaign,
)

if TYPE_CHECKING:  # imported when the command runs (start-up time)
    import pandas as pd

    from pipeline.core.io import Provenance

QUIET_HELP = "no summary line on success (also under make -s)"


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "ingest", help="read one raw mocap or load-cell log into a table",
        description="Read a raw log into the pose table or the load-cell table "
        "(DESIGN.md), written as Parquet or CSV with provenance.",
    )
    kinds = p.add_subparsers(dest="ingest_kind", metavar="KIND")
    kinds.required = True
    m = kinds.add_parser(
        "mocap", help="motion capture: ROS1/ROS2 bag, .mcap, .db3, QTM .tsv, Motive / Vicon / "
        "EuRoC / plain .csv, TUM .txt",
        description="Read motion capture into the pose table. Bags need --body NAME=TOPIC "
        "(TOPIC#child_frame for tf); QTM exports take --body NAME=QTM_BODY (default: every "
        "body); CSV files take --body NAME=PREFIX and --csv KEY=VALUE (the [runs.X.csv] "
        "keys of pipeline/ingest/csvpose.py, e.g. time_column=t position_unit=mm). Motive and "
        "Vicon exports take --body NAME=RIGID_BODY (default: every rigid body); TUM and "
        "EuRoC files hold one body (--body NAME= names it). `reconflab inspect FILE` lists "
        "what a file holds; docs/formats.md describes every format.",
    )
    m.add_argument("file", type=Path, help="the raw file (or ROS2 bag folder)")
    m.add_argument("--body", action="append", default=[], metavar="NAME=TOPIC",
                   help="a tracked body and its topic / QTM body / column prefix (repeat)")
    m.add_argument("--time-source", choices=("header", "record"), default="header",
                   help="bags: header stamps (default) or record times")
    m.add_argument("--csv", action="append", default=[], metavar="KEY=VALUE",
                   help="CSV mapping key (repeat), e.g. time_column=time or columns.A.x=px")
    m.add_argument("--format", dest="mocap_format", metavar="FORMAT", default=None,
                   help="the file's format (ros1, ros2, qtm, motive, vicon, vicon_euler_xyz, "
                   "tum, euroc, csv); default: by its suffix and first line")
    m.add_argument("--frozen-repeats", action="append", default=[], metavar="POLICY",
                   help="drop (held samples) or keep exact repeats of a pose, for every body "
                        "or NAME=POLICY (repeat); default by source: drop for mocap poses "
                        "and exports, keep for Odometry, tf and PoseWithCovarianceStamped")
    m.add_argument("--out", type=Path, required=True, help="OUT.parquet or OUT.csv")
    m.add_argument("--quiet", action="store_true", help=QUIET_HELP)
    m.set_defaults(func=run_mocap)
    lc = kinds.add_parser(
        "loadcell", help="load-cell CSV log",
        description="Read a load-cell CSV log into t, pwm, cell_1..cell_k (N, tared), thrust. "
        "Defaults are the manifest's [loadcell] defaults (docs/formats.md).",
    )
    lc.add_argument("file", type=Path, help="the CSV log")
    lc.add_argument("--out", type=Path, required=True, help="OUT.parquet or OUT.csv")
    lc.add_argument("--cells", nargs="+", metavar="COLUMN", help="the cell columns")
    lc.add_argument("--units", choices=CELL_UNITS,
                    help="cell units: counts (with --scale), N, or a force unit mN, kgf, gf, "
                         "lbf, ozf (default: as every cell's name states, e.g. 'weight[g]' -> "
                         "gf; else N); a unit that contradicts a cell's name is refused")
    lc.add_argument("--scale", nargs="+", type=float, metavar="N_PER_COUNT",
                    help="N per count, one per cell (units counts)")
    lc.add_argument("--offset", nargs="+", type=float, help="subtracted before scaling, per cell")
    lc.add_argument("--sample-rate-hz", "--sample-rate", dest="sample_rate", type=float,
                    metavar="HZ",
                    help="time from the sample rate (no time column unless --time-column)")
    lc.add_argument("--time-column", help="time column, s (default t)")
    lc.add_argument("--pwm-column", help="command column (default pwm), in --command-unit")
    lc.add_argument("--neutral-pwm-us", "--neutral-pwm", dest="neutral_pwm", type=float,
                    metavar="US", help="neutral PWM, us (1500)")
    lc.add_argument("--command-unit", choices=COMMAND_UNITS,
                    help="unit of the command column: us (default), counts (with "
                         "--command-full-scale), percent (duty cycle) or rpm")
    lc.add_argument("--command-full-scale", type=float, metavar="COUNTS",
                    help="the largest count of a raw command (65535 for 16 bits)")
    lc.add_argument("--neutral-command", type=float, metavar="VALUE",
                    help="command of zero thrust in --command-unit (default: 1500 us, else 0)")
    lc.add_argument("--tare-s", type=float, metavar="S",
                    help="tare over the first S seconds (default: detect the neutral start)")
    lc.add_argument("--rating-kg", type=float, help="the cells' rated capacity, kg")
    lc.add_argument("--resolution-n", type=float, help="the cells' resolution, N")
    lc.add_argument("--quiet", action="store_true", help=QUIET_HELP)
    lc.set_defaults(func=run_loadcell)
    r = sub.add_parser(
        "ingest-run", help="ingest one stream of a manifest run (called by make)",
        description="Ingest the mocap, pwm or loadcell stream of RUN from MANIFEST "
        "(raw/<campaign>/campaign.toml) into FILE.",
    )
    r.add_argument("manifest", type=Path, help="the campaign manifest")
    r.add_argument("run", help="the run name")
    r.add_argument("--stream", choices=("mocap", "pwm", "loadcell"), required=True)
    r.add_argument("--out", type=Path, required=True, help="FILE.parquet or FILE.csv")
    r.add_argument("--quiet", action="store_true", help=QUIET_HELP)
    r.set_defaults(func=run_ingest_run)



def _pairs(values: list[str], option: str, where: Path) -> dict[str, str]:
    out: dict[str, str] = {}
    for v in values:
        key, sep, value = v.partition("=")
        if not sep or not key.strip():
            raise IngestError(where, f"{option} {v!r}: expected NAME=VALUE")
        if key.strip() in out:
            raise IngestError(where, f"{option} {key.strip()!r} given twice")
        out[key.strip()] = value.strip()
    return out


def _csv_table(pairs: dict[str, str]) -> dict[str, object]:
    table: dict[str, object] = {}
    columns: dict[str, str] = {}
    for key, value in pairs.items():
        if key.startswith("columns."):
            columns[key[len("columns."):]] = value
        elif key == "min_repeats":
            table[key] = int(value) if value.lstrip("-").isdigit() else value
        else:
            table[key] = value
    if columns:
        table["columns"] = columns
    return table


def run_mocap(args: argparse.Namespace) -> int:
    from pipeline.core.io import Provenance, check_out
    from pipeline.core.settings_csv import CsvPoseSpec
    from pipeline.ingest.dispatch import mocap_format, read_mocap

    check_out(args.out, [args.file])
    bodies = _pairs(args.body, "--body", args.file)
    if not args.file.exists():
        raise IngestError(args.file, "file not found")
    fmt = mocap_format(args.file, getattr(args, "mocap_format", None))
    if fmt in ("ros1", "ros2") and not bodies:
        from pipeline.ingest.bags import list_topics

        have = ", ".join(f"{t} ({m})" for t, m in list_topics(args.file).items()) or "none"
        raise IngestError(args.file, f"name the bodies with --body NAME=TOPIC; topics it has: "
                                     f"{have}")
    if fmt == "csv" and not bodies:
        raise IngestError(args.file, "name the bodies with --body NAME=PREFIX (the CSV's "
                                     "column prefix, e.g. --body A=rov for rov.x, rov.y, ...; "
                                     f"`reconflab inspect {args.file}` lists them)")
    csv = _csv_table(_pairs(args.csv, "--csv", args.file)) if args.csv else None
    spec = (CsvPoseSpec.from_mapping(csv, bodies, "--csv", args.file)
            if csv is not None and fmt == "csv" else None)
    frozen = _frozen_option(args.frozen_repeats, args.file)
    table = read_mocap(args.file, bodies, args.time_source, spec, csv_where="--csv",
                       manifest=args.file, frozen=frozen, frozen_where="--frozen-repeats",
                       fmt=fmt)
    params = {"format": fmt, "bodies": bodies, "time_source": args.time_source}
    if csv:
        params["csv"] = csv
    if frozen is not None:
        params["frozen_repeats"] = frozen
    _write(args.out, table, Provenance("ingest", (str(args.file),), params),
           table.attrs.get("metadata", {}), args.quiet)
    return 0


def _frozen_option(values: list[str], where: Path) -> str | dict[str, str] | None:
    """``--frozen-repeats drop|keep`` (every body) or ``NAME=drop|keep`` (repeat)."""
    if not values:
        return None
    allowed = ", ".join(FROZEN_POLICIES)
    if len(values) == 1 and "=" not in values[0]:
        if values[0] not in FROZEN_POLICIES:
            raise IngestError(where, f"--frozen-repeats {values[0]!r}: use one of {allowed} "
                                     "(or NAME=POLICY)")
        return values[0]
    pairs = _pairs(values, "--frozen-repeats", where)
    for name, policy in pairs.items():
        if policy not in FROZEN_POLICIES:
            raise IngestError(where, f"--frozen-repeats {name}={policy}: use one of {allowed}")
    return pairs


def _write(out: Path, table: pd.DataFrame, provenance: Provenance, metadata: dict[str, Any],
           quiet: bool) -> None:
    """Write the table atomically, then its one summary line on stderr (unless quiet)."""
    from pipeline.core.io import write_table

    write_table(out, table, provenance, metadata=metadata)
    say(ingest_summary(out, table, metadata), quiet)


def _loadcell_calibration(args: argparse.Namespace) -> LoadCellCalibration:
    base = LoadCellCalibration()
    time_column = args.time_column if args.time_column else (
        None if args.sample_rate is not None else base.time_column)
    option = {"cells": "--cells", "units": "--units", "scale": "--scale",
              "offset": "--offset", "sample_rate_hz": "--sample-rate-hz", "tare_s": "--tare-s",
              "command_unit": "--command-unit", "command_full_scale": "--command-full-scale",
              "neutral_command": "--neutral-command"}
    units = args.units
    if units is None and args.cells and not args.scale:  # as the names state, never guessed
        stated = {force_unit_from_name(c) for c in args.cells}
        units = stated.pop() if len(stated) == 1 and None not in stated else None
    if (args.command_unit not in (None, "us") and args.neutral_pwm is not None):
        raise IngestError(args.file, f"--neutral-pwm-us is in us; with --command-unit "
                                     f"{args.command_unit} give --neutral-command")
    try:  # LoadCellCalibration checks its values (the manifest's rules)
        return replace(
            base,
            cells=tuple(args.cells) if args.cells else base.cells,
            units=units or base.units,
            scale=tuple(args.scale) if args.scale else base.scale,
            offset=tuple(args.offset) if args.offset else base.offset,
            sample_rate_hz=(args.sample_rate if args.sample_rate is not None
                            else base.sample_rate_hz),
            time_column=time_column,
            pwm_column=args.pwm_column or base.pwm_column,
            neutral_pwm_us=(args.neutral_pwm if args.neutral_pwm is not None
                            else base.neutral_pwm_us),
            tare_s=args.tare_s,
            rating_kg=args.rating_kg,
            resolution_n=args.resolution_n,
            command_unit=args.command_unit or base.command_unit,
            command_full_scale=args.command_full_scale,
            neutral_command=args.neutral_command,
        )
    except ManifestError as err:
        flag = option.get(err.key or "", "the calibration options")
        raise IngestError(args.file, f"{flag}: {err.message}") from err


def run_loadcell(args: argparse.Namespace) -> int:
    from pipeline.core.io import Provenance, check_out
    from pipeline.ingest.loadcell import check_cell_units, read_loadcell

    check_out(args.out, [args.file])
    cal = _loadcell_calibration(args)
    if args.units:
        check_cell_units(cal, args.file, f"--units {cal.units}",
                         "give --units {unit}, or leave it out to read the unit the name states")
    else:  # the names state different units (or some none): N, the default, for all
        check_cell_units(cal, args.file, f"the default --units {cal.units}",
                         "the cells' names state different units, or some none: rename "
                         "them to state one")
    table = read_loadcell(args.file, cal)
    _write(args.out, table, Provenance("ingest", (str(args.file),),
                                       {"stream": "loadcell", "loadcell": asdict(cal)}),
           table.attrs.get("metadata", {}), args.quiet)
    return 0


def run_ingest_run(args: argparse.Namespace) -> int:
    from pipeline.core.io import Provenance
    from pipeline.ingest.dispatch import ingest_run

    campaign, run = load_run_campaign(args.manifest, args.run)
    from pipeline.core.io import check_out

    check_out(args.out, [Path(f) for f in run.files] + [campaign.manifest])
    result = ingest_run(campaign, args.run, args.stream)
    _write(args.out, result.table, Provenance("ingest", result.inputs, result.parameters),
           result.metadata, args.quiet)
    return 0
