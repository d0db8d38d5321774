"""``reconflab thrust`` and ``reconflab thrust-run``: the thruster calibration stage.

``thrust LOG_OR_TABLE --out fit.json`` fits one input: a filtered load-cell table (the
filter stage's output), an ingested but unfiltered one, a raw load-cell CSV log (ingested
and filtered here with the pipeline's stages), a table of (PWM, thrust) points such
as a manufacturer's chart, or a Tyto Robotics / RCbenchmark thrust-stand export
(:mod:`pipeline.ingest.thruststand`). The command is in microseconds unless
``--command-unit`` states counts (with ``--command-full-scale``), percent or rpm; the fit
document states the unit beside every command value (``command``).

A CSV without a time column is a table of points when each command appears once; when
commands repeat it is a log without time stamps and is refused unless ``--sample-rate-hz``
gives its rate (then a log) or ``--kind table`` asks for every row as a point (then the fit
document carries a warning: transients are fitted too).

``thrust-run MANIFEST RUN --in LOADCELL_FILTERED --out FIT`` is what make calls per thrust
run. Both write the thrust-fit JSON of docs/formats.md.
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path
from typing import Any

from pipeline.core.command import COMMAND_UNITS, CommandUnit
from pipeline.core.errors import PipelineError, ThrustFitError
from pipeline.core.forceunits import FORCE_UNITS, unit_contradiction, unit_note
from pipeline.core.manifest import (
    DEADBAND_FORMS,
    OFFSET_MODES,
    OUTLIER_ACTIONS,
    REVERSE_MODES,
    ThrustFitSettings,
)

KINDS = ("auto", "filtered", "loadcell", "log", "table", "stand")


def _range(text: str) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in text.split(":"))
    except ValueError:
        raise ThrustFitError(None, "expected LO:HI in us (e.g. 1500:1700)",
                             key="pwm_range_us") from None
    if not lo < hi:
        raise ThrustFitError(None, "needs LO < HI", key="pwm_range_us")
    return lo, hi


def _deadband(text: str) -> float | str:
    if text == "auto":
        return "auto"
    try:
        return float(text)  # the range is checked by ThrustFitSettings
    except ValueError:
        raise ThrustFitError(None, "expected 'auto' or a half-width in us",
                             key="deadband_us") from None


def _trim(text: str) -> tuple[float, float]:
    try:
        parts = [float(v) for v in text.split(":")]
    except ValueError:
        raise ThrustFitError(None, "expected START[:END] in s", key="trim_s") from None
    if len(parts) not in (1, 2) or min(parts) < 0:
        raise ThrustFitError(None, "expected START[:END] >= 0 s", key="trim_s")
    return parts[0], parts[-1]


def _per_cell(text: str | None, k: int, key: str) -> tuple[float, ...]:
    if not text:
        return ()
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise ThrustFitError(None, "expected numbers separated by commas", key=key) from None
    if len(values) == 1:
        values *= k
    if len(values) != k:
        raise ThrustFitError(None, f"give one value or one per cell ({k}), got {len(values)}",
                             key=key)
    return tuple(values)


# parameter (ThrustFitSettings, FitOptions, PlateauSettings, LoadCellCalibration) ->
# (the option that sets it, its argparse dest)
OPTIONS = {
    "neutral_pwm_us": ("--neutral-pwm-us", "neutral"),
    "pwm_range_us": ("--pwm-range-us", "pwm_range"),
    "reverse": ("--reverse", "reverse"),
    "deadband_us": ("--deadband-us", "deadband"),
    "deadband_form": ("--deadband-form", "deadband_form"),
    "offset": ("--offset", "offset"),
    "trim_s": ("--trim-s", "trim"),
    "trim_start_s": ("--trim-s", "trim"),
    "trim_end_s": ("--trim-s", "trim"),
    "min_dwell_s": ("--min-dwell-s", "min_dwell"),
    "min_duration_s": ("--min-dwell-s", "min_dwell"),
    "pwm_tolerance_us": ("--pwm-tolerance-us", "pwm_tolerance"),
    "cutoff_hz": ("--cutoff-hz", "cutoff"),
    "order": ("--order", "order"),
    "mean_window": ("--mean-window", "mean_window"),
    "mean_window_s": ("--mean-window-s", "mean_window_s"),
    "outliers": ("--outliers", "outliers"),
    "holdout_pwm_us": ("--holdout-pwm-us", "holdout"),
    "command_unit": ("--command-unit", "command_unit"),
    "command_full_scale": ("--command-full-scale", "command_full_scale"),
    "scale": ("--cell-scale", "cell_scale"),
    "offset_counts": ("--cell-offset", "cell_offset"),
    "vehicle_mass_kg": ("--vehicle-mass-kg", "vehicle_mass_kg"),
}


def _option_origins(args: argparse.Namespace, path: Path) -> dict[str, Any]:
    """The settings given as options, as Origins (``--pwm-range-us = "1700"``) on ``path``,
    so that an error names the option and its value."""
    from pipeline.core.errors import Origin

    out = {}
    for param, (flag, dest) in OPTIONS.items():
        value = getattr(args, dest, None)
        if value is not None:
            out[param] = Origin(path, flag, value)
    return out


def _add_fit_options(p: argparse.ArgumentParser, neutral_default: str, defaults: str) -> None:
    """The fit options; each left out takes its value from ``defaults`` (the built-in
    settings, or the run's ``[fit]`` in the manifest)."""
    g = p.add_argument_group("fit", f"options left out take {defaults}")
    g.add_argument("--neutral-pwm-us", "--neutral", "--neutral-command", dest="neutral",
                   type=float, default=None,
                   help=f"neutral command (zero thrust), in the command unit: us unless "
                        f"--command-unit says otherwise (default: {neutral_default})")
    g.add_argument("--pwm-range-us", "--range", dest="pwm_range", metavar="LO:HI",
                   help="fit only the points with LO <= PWM <= HI, us (default: all)")
    g.add_argument("--separate-reverse", dest="reverse", action="store_const", default=None,
                   const="separate", help="fit forward (n > 0) and reverse (n < 0) thrust as "
                                          "two curves (same as --reverse separate)")
    g.add_argument("--reverse", choices=REVERSE_MODES, default=None,
                   help="one curve for both directions, two, or auto: two when the data has "
                        "both and an F-test rejects one common curve at 1 %% (default: auto)")
    g.add_argument("--deadband-us", "--deadband", dest="deadband", default=None,
                   metavar="auto|US",
                   help="deadband half-width around neutral, us, or 'auto' to estimate it "
                        "from the zero-force range (default: 0)")
    g.add_argument("--deadband-form", choices=DEADBAND_FORMS, default=None,
                   help="shifted: n measured from the deadband edge (fits the T200); zeroed: "
                        "the curve at n, zero inside (default: shifted)")
    g.add_argument("--offset", choices=OFFSET_MODES, default=None,
                   help="fit a nuisance force offset (residual tare); auto: for load-cell "
                        "records, not for tables of points (default: auto)")
    g.add_argument("--unweighted", action="store_true", default=None,
                   help="ordinary least squares even when the points have standard errors")
    g.add_argument("--trim-s", "--trim", dest="trim", metavar="START[:END]",
                   help="seconds cut after each PWM step (and before the next); default: from "
                        "the settling of the filtered force")
    g.add_argument("--min-dwell-s", "--min-dwell", dest="min_dwell", type=float, default=None,
                   help="shortest PWM plateau, s (default: 5)")
    g.add_argument("--pwm-tolerance-us", "--pwm-tolerance", dest="pwm_tolerance", type=float,
                   default=None,
                   help="command jitter within one plateau, in the command unit (default: "
                        "2 us, 2 counts, 0.2 %%, 50 rpm)")
    g.add_argument("--outliers", choices=OUTLIER_ACTIONS, default=None,
                   help="a plateau the outlier test flags (studentized residual, Bonferroni "
                        "at 5 %%, docs/formats.md): keep it (flagged) or exclude it and refit "
                        "(default: keep)")
    g.add_argument("--holdout-pwm-us", dest="holdout", type=float, default=None,
                   metavar="US",
                   help="leave the plateaus at this PWM level out of the fit and predict "
                        "them with their 95 %% prediction interval (default: none)")
    g.add_argument("--vehicle", help="vehicle name recorded in the fit")
    g.add_argument("--figure", type=Path, metavar="FIG.svg|pdf|png",
                   help="also draw the fit (points, curve with 95 %% band, residuals)")


def _fit(args: argparse.Namespace, base: ThrustFitSettings) -> ThrustFitSettings:
    """``base`` with the fit options given on the command line."""
    given: dict[str, Any] = {
        "reverse": args.reverse,
        "deadband_form": args.deadband_form,
        "offset": args.offset,
        "weighted": None if args.unweighted is None else not args.unweighted,
        "min_dwell_s": args.min_dwell,
        "pwm_tolerance_us": args.pwm_tolerance,
        "outliers": args.outliers,
        "holdout_pwm_us": args.holdout,
    }
    if args.deadband is not None:
        given["deadband_us"] = _deadband(args.deadband)
    if args.pwm_range is not None:
        given["pwm_range_us"] = _range(args.pwm_range)
    if args.trim is not None:
        given["trim_s"] = _trim(args.trim)
    try:  # ThrustFitSettings checks its values (the manifest's rules)
        return replace(base, **{k: v for k, v in given.items() if v is not None})
    except PipelineError as err:  # named by the caller's located(), with the option
        raise ThrustFitError(None, err.message, key=err.key) from err


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "thrust", help="fit the PWM-to-thrust curve of a load-cell log or a table of points",
        description="Fit f = K_L n + K_Q |n| n (n = PWM - neutral, paper eq. 34) to the PWM "
        "plateaus of a load-cell log, or to a table of (PWM, thrust) points, by weighted "
        "least squares; compare with the classic K |n| n by AIC; write the thrust-fit JSON.",
    )
    p.add_argument("input", type=Path, metavar="LOG_OR_TABLE",
                   help="load-cell table (.parquet/.csv), raw load-cell CSV log, or a CSV of "
                        "(PWM, thrust) points")
    p.add_argument("--out", type=Path, required=True, help="the thrust-fit JSON to write")
    p.add_argument("--kind", choices=KINDS, default="auto",
                   help="what the input is (default: auto: a time column makes it a log; "
                        "a pipeline table's provenance tells filtered from unfiltered)")
    g = p.add_argument_group("columns")
    g.add_argument("--pwm-column", help="PWM column, us (default: 'pwm', or the one column "
                                        "named like PWM in a table)")
    g.add_argument("--force-column", help="force column of a table (default: the one named "
                                          "like force/thrust), or the single force channel of "
                                          "a log without cell columns")
    g.add_argument("--force-unit", choices=tuple(FORCE_UNITS),
                   help="unit of the force column (default: as its name states, e.g. "
                        "'Thrust (kgf)', 'weight[g]', 'thrust_N'; N for the cell_k and thrust "
                        "columns of logs); a unit that contradicts the name is refused")
    g.add_argument("--time-column", default="t", help="time column of a log, s (default: t)")
    g.add_argument("--sample-rate-hz", dest="sample_rate", type=float, default=None,
                   metavar="HZ", help="a log without a time column: its rate, Hz (t = i / rate)")
    g = p.add_argument_group("command unit (docs/formats.md)")
    g.add_argument("--command-unit", choices=COMMAND_UNITS, default=None,
                   help="unit of the command column: us (ESC pulse width, default), counts "
                        "(raw, with --command-full-scale), percent (duty cycle) or rpm")
    g.add_argument("--command-full-scale", type=float, default=None, metavar="COUNTS",
                   help="the largest count of a raw command (65535 for 16 bits)")
    g.add_argument("--cells", help="comma-separated cell columns of a raw log "
                                   "(default: cell_1, cell_2, ...)")
    g.add_argument("--cell-scale", metavar="N_PER_COUNT[,...]",
                   help="the cells are raw ADC counts: N per count, one value or one per cell")
    g.add_argument("--cell-offset", metavar="COUNTS[,...]",
                   help="zero of each cell in counts (with --cell-scale; default 0)")
    g = p.add_argument_group("raw-log filter (paper sec. VI-C)")
    g.add_argument("--cutoff-hz", "--cutoff", dest="cutoff", type=float, default=2.0,
                   help="Butterworth cutoff, Hz")
    g.add_argument("--order", type=int, default=6, help="Butterworth order")
    g.add_argument("--mean-window-s", dest="mean_window_s", type=float, default=None,
                   metavar="S", help="moving-mean window, s (default 2.5: the paper's 500 "
                                     "samples at 200 Hz); in samples: the window times the "
                                     "log's rate")
    g.add_argument("--mean-window", type=int, default=None, metavar="N",
                   help="the old spelling, in samples (500 at 200 Hz is 2.5 s)")
    _add_fit_options(p, "the table's metadata, else 1500", "the built-in defaults")
    p.add_argument("--vehicle-mass-kg", type=float, default=None, metavar="KG",
                   help="the vehicle's mass: warn when the fitted thrust peaks above "
                        "10 times its weight (a force unit wrong)")
    p.set_defaults(func=run_thrust)

    q = sub.add_parser(
        "thrust-run", help="fit the thrust curve of one thrust run of a campaign",
        description="Fit the filtered load-cell table of a thrust run (made by filter-run) and "
        "write its thrust-fit JSON; PWM comes from the table or the run's pwm_schedule.",
    )
    q.add_argument("manifest", type=Path, help="raw/<campaign>/campaign.toml")
    q.add_argument("run", help="the thrust run's name")
    q.add_argument("--in", dest="input", type=Path, required=True,
                   help="the run's loadcell_filtered.parquet")
    q.add_argument("--out", type=Path, required=True, help="the thrust_fit.json to write")
    _add_fit_options(q, "the run's [loadcell] neutral_pwm_us",
                     "the run's [fit] in the manifest (else the built-in defaults)")
    q.set_defaults(func=run_thrust_run)

    f = sub.add_parser(
        "thrust-figure", help="compare thrust fits (vehicles, voltages) in one figure",
        description="Draw several thrust-fit JSON files in one Fig.-7-style figure: points "
        "with 95 %% error bars, fitted curves with their 95 %% band, residuals.",
    )
    f.add_argument("fits", type=Path, nargs="+", metavar="FIT", help="thrust-fit JSON files")
    f.add_argument("--out", type=Path, required=True, metavar="FIG.svg|pdf|png")
    f.add_argument("--label", action="append", default=None,
                   help="legend label of each FIT, in order (default: vehicle, run or file)")
    f.add_argument("--title", help="figure title")
    f.set_defaults(func=run_thrust_figure)


def _settings(fit: ThrustFitSettings, min_trim_s: float) -> Any:
    from pipeline.thrust.plateaus import PlateauSettings

    start, end = fit.trim_s if fit.trim_s is not None else (None, None)
    return PlateauSettings(pwm_tolerance_us=fit.pwm_tolerance_us, min_duration_s=fit.min_dwell_s,
                           trim_start_s=start, trim_end_s=end, min_trim_s=min_trim_s)


def _options(fit: ThrustFitSettings, neutral: float, is_log: bool) -> Any:
    from pipeline.thrust.fit import FitOptions

    offset = {"auto": is_log, "fit": True, "none": False}[fit.offset]
    return FitOptions(neutral_pwm_us=neutral, pwm_range_us=fit.pwm_range_us,
                      reverse=fit.reverse, deadband_us=fit.deadband_us,
                      deadband_form=fit.deadband_form, weighted=fit.weighted, offset=offset,
                      holdout_pwm_us=fit.holdout_pwm_us)


def _fit_series(series: Any, fit: ThrustFitSettings, neutral: float, source: str,
                symbol: str = "us") -> tuple[Any, Any, dict[str, Any], dict[str, Any]]:
    """(calibration, plateaus, provenance parameters, the checks' document keys)."""
    from pipeline.thrust.checks import review_fit
    from pipeline.thrust.fit import fit_calibration
    from pipeline.thrust.plateaus import detect_plateaus, tare_reference
    from pipeline.thrust.series import check_mean_window

    settings = _settings(fit, series.settle_s)
    window = check_mean_window(series, fit.min_dwell_s, fit.pwm_tolerance_us, source)
    plateaus = detect_plateaus(series.t, series.pwm, series.force, settings, source)
    tare = tare_reference(plateaus, series.metadata)
    options = _options(fit, neutral, True)
    cal = fit_calibration(plateaus.points(), options, source, tare)
    cal, review = review_fit(cal, lambda pts: fit_calibration(pts, options, source, tare),
                             plateaus, action=fit.outliers, tare=tare, rows=len(series.t),
                             unit=symbol)
    params = {"plateaus": vars(settings), "fit": _fit_params(cal.options),
              "filter_settle_s": series.settle_s, "outliers": fit.outliers}
    if window is not None:
        params["mean_window"] = window
    return cal, plateaus, params, review.document()


def _with_checks(extra: dict[str, Any], checks: dict[str, Any]) -> dict[str, Any]:
    """``extra`` with the checks' keys; their warnings after any already there (the key
    is left out when there is none)."""
    warnings = [*extra.get("warnings", ()), *checks.get("warnings", ())]
    out = {**extra, **{k: v for k, v in checks.items() if k != "warnings"}}
    if warnings:
        out["warnings"] = warnings
    return out


def _table_checks(cal: Any, symbol: str) -> dict[str, Any]:
    """The checks of a table of points: its minimums only (no plateaus to test)."""
    from pipeline.thrust.checks import review_fit

    _, review = review_fit(cal, lambda pts: cal, None, unit=symbol)
    return review.document()


def _fit_params(opts: Any) -> dict[str, Any]:
    return {k: (list(v) if isinstance(v, tuple) else v) for k, v in vars(opts).items()}


def _write(args: argparse.Namespace, doc: dict[str, Any], inputs: list[str],
           params: dict[str, Any], vehicle_mass_kg: float | None = None) -> None:
    """Check the fit's plausibility (its warnings join the document's), then write it and
    the figure when asked."""
    from pipeline.core.io import Provenance, write_bytes, write_json
    from pipeline.thrust.plausibility import plausibility

    check = plausibility(doc, vehicle_mass_kg)
    doc["plausibility"] = check.as_dict()
    if check.warnings:
        doc["warnings"] = [*(doc.get("warnings") or []), *check.warnings]
    prov = Provenance("thrust", tuple(inputs), params)
    blob = None
    if args.figure is not None:
        from pipeline.thrust.figure import figure_bytes, thrust_figure

        fmt = args.figure.suffix.lstrip(".").lower()
        if fmt not in ("svg", "pdf", "png"):
            raise ThrustFitError(args.figure, "figure must end in .svg, .pdf or .png")
        label = doc.get("vehicle") or doc.get("run") or Path(str(doc["source"])).stem
        blob = figure_bytes(thrust_figure({label: doc}), fmt)
    write_json(args.out, doc, prov, kind="thrust_fit")
    if blob is not None:
        write_bytes(args.figure, blob, prov)


def _detect_kind(path: Path, args: argparse.Namespace) -> tuple[str, Any]:
    """(kind, table) of the input; see --kind."""
    import pandas as pd

    from pipeline.core.io import read_table
    from pipeline.ingest.thruststand import is_stand_export

    if not path.exists():
        raise ThrustFitError(path, "file not found")
    if path.suffix == ".parquet":
        df = read_table(path)
    elif path.suffix == ".csv":
        try:
            df = read_table(path)
        except (ValueError, pd.errors.ParserError) as err:
            raise ThrustFitError(path, f"not a readable CSV file ({err})") from err
        df.columns = [str(c).replace("\ufeff", "").strip() for c in df.columns]
        keep = [i for i, c in enumerate(df.columns) if (c and not c.startswith("Unnamed:"))
                or df.iloc[:, i].notna().any()]  # the empty column of a trailing comma
        df = df.iloc[:, keep]
    else:
        raise ThrustFitError(path, "expected a .csv or .parquet file")
    if df.empty:
        raise ThrustFitError(path, "no data rows")
    if args.kind != "auto":
        return args.kind, df
    if is_stand_export(df.columns):
        return "stand", df
    if args.time_column not in df.columns:
        return ("log" if args.sample_rate is not None else "table"), df
    stage = (df.attrs.get("provenance") or {}).get("stage")
    meta = df.attrs.get("metadata") or {}
    if stage == "filter" or "filter" in meta:
        return "filtered", df
    if stage == "ingest" or "tare" in meta:
        return "loadcell", df
    return "log", df


def run_thrust(args: argparse.Namespace) -> int:
    from pipeline.core.errors import located

    origins = _option_origins(args, args.input)
    if "mean_window" in origins:  # the old spelling, in samples
        origins["mean_window_s"] = origins["mean_window"]
    with located(args.input, origins):  # errors name no file
        return _run_thrust(args)


def _command(args: argparse.Namespace, meta: dict[str, Any]) -> CommandUnit:
    """The command unit from the options, else the table's metadata, else us."""
    from pipeline.thrust.series import command_from_metadata

    if args.command_unit is None and args.command_full_scale is None:
        return command_from_metadata(meta)
    try:
        return CommandUnit(args.command_unit or "us", args.command_full_scale)
    except PipelineError as err:
        raise ThrustFitError(None, err.message, key=err.key) from err


LOG_RUN_ROWS = 5  # rows per command (median run) from which a table is a log without time


def _repeats_warning(pts: Any, df: Any, args: argparse.Namespace, source: str) -> str | None:
    """A table whose commands are held for several rows in a row (median run >=
    ``LOG_RUN_ROWS``) is a log without time: refused in auto mode, fitted point by point with
    a warning under ``--kind table``. A chart (one row per command) or a few replicates per
    command are points."""
    import numpy as np

    runs = np.diff(np.flatnonzero(np.r_[True, np.diff(pts.pwm) != 0, True]))
    if not len(runs) or float(np.median(runs)) < LOG_RUN_ROWS:
        return None
    n, levels = len(pts), len(np.unique(pts.pwm))
    what = (f"{n} rows hold only {levels} distinct command values, each held for "
            f"{float(np.median(runs)):g} rows (median): a log without time stamps, not a "
            f"table of points")
    if args.kind == "auto":
        raise ThrustFitError(source, f"no time column {args.time_column!r} and {what}; give "
                                     f"the time column (--time-column) or the log's rate "
                                     f"(--sample-rate-hz), or --kind table to fit every row "
                                     f"as a point (transients included)")
    return (f"fitted point by point: {what}; no time column, so no plateau detection, "
            f"filter or settling trim: transients are fitted too and the intervals ignore "
            f"their correlation")


def _neutral(args: argparse.Namespace, meta: dict[str, Any], command: CommandUnit,
             kind: str) -> float:
    if args.neutral is not None:
        return args.neutral
    if "neutral_pwm" in meta:
        return float(meta["neutral_pwm"])
    if kind == "stand" and command.unit == "us":
        from pipeline.ingest.thruststand import STAND_NEUTRAL_US

        return STAND_NEUTRAL_US
    return command.neutral


def _run_thrust(args: argparse.Namespace) -> int:
    from pipeline.core.errors import IngestError
    from pipeline.core.io import sha256_file
    from pipeline.core.manifest import LoadCellCalibration
    from pipeline.filter.filtering import FilterParams
    from pipeline.thrust.document import fit_document
    from pipeline.thrust.fit import fit_calibration
    from pipeline.thrust.points import ThrustPoints, points_from_table, unit_from_name
    from pipeline.thrust.series import cell_columns, series_from_log, series_from_table

    path: Path = args.input
    source = str(path)
    mass = getattr(args, "vehicle_mass_kg", None)
    if mass is not None and not mass > 0:
        raise ThrustFitError(None, f"must be positive, got {mass:g} kg", key="vehicle_mass_kg")
    kind, df = _detect_kind(path, args)
    meta = df.attrs.get("metadata") or {}
    command = _command(args, meta)
    fit = _fit(args, ThrustFitSettings())
    if args.pwm_tolerance is None:
        fit = replace(fit, pwm_tolerance_us=command.tolerance)
    neutral = _neutral(args, meta, command, kind)
    extra: dict[str, Any] = {"input_kind": kind, "command": command.as_dict(neutral)}
    notes: list[str] = []
    if kind == "stand":
        from pipeline.ingest.thruststand import STAND_NEUTRAL_US, read_stand_export

        if command.unit != "us":
            raise ThrustFitError(None, "a Tyto / RCbenchmark export's ESC signal is in us",
                                 key="command_unit")
        try:
            stand = read_stand_export(df, path)
        except IngestError as err:
            raise ThrustFitError(path, err.message) from err
        notes += list(stand.notes)
        if args.force_unit is not None:
            _check_force_unit([stand.columns["thrust"]], args.force_unit, source)
        if args.neutral is None:
            notes.append(f"neutral {STAND_NEUTRAL_US:g} us: the zero throttle of a one-way "
                         f"hobby ESC; give --neutral-pwm-us for another")
        extra["columns"] = stand.columns
        if stand.kind == "points":
            pts = ThrustPoints(stand.table["pwm"].to_numpy(), stand.table["thrust"].to_numpy())
            command.check(pts.pwm, source)
            cal = fit_calibration(pts, _options(fit, neutral, False), source)
            doc = fit_document(cal, vehicle=args.vehicle, source=source,
                               source_sha256=sha256_file(path), notes=tuple(notes),
                               extra=_with_checks(extra, _table_checks(cal, command.symbol)))
            _write(args, doc, [source], {"kind": "stand", "columns": stand.columns,
                                         "fit": _fit_params(cal.options)}, mass)
            return 0
        df = stand.table  # a time series: one force channel in N
        kind_log = LoadCellCalibration(cells=("thrust",), units="N", time_column="t",
                                       pwm_column="pwm", neutral_pwm_us=neutral)
    if kind == "table":
        pts, cols = points_from_table(df, pwm_column=args.pwm_column,
                                      force_column=args.force_column,
                                      force_unit=args.force_unit, source=source,
                                      command=command)
        warning = _repeats_warning(pts, df, args, source)
        cal = fit_calibration(pts, _options(fit, neutral, False), source)
        extra["columns"] = cols
        if warning:
            extra["warnings"] = [warning]
        if args.force_unit is None:
            notes += [n for n in (unit_note([cols["force_column"]], cols["force_unit"],
                                            "--force-unit"),) if n]
        extra = _with_checks(extra, _table_checks(cal, command.symbol))
        doc = fit_document(cal, vehicle=args.vehicle, source=source,
                           source_sha256=sha256_file(path), notes=tuple(notes), extra=extra)
        params = {"kind": kind, "columns": cols, "fit": _fit_params(cal.options)}
        _write(args, doc, [source], params, mass)
        return 0
    if args.mean_window is not None and args.mean_window_s is not None:
        raise ThrustFitError(None, "give the window once: --mean-window-s (s) or the old "
                                   "--mean-window (samples)", key="mean_window_s")
    window_s = (None if args.mean_window is not None else
                args.mean_window_s if args.mean_window_s is not None else 2.5)
    try:
        filt = FilterParams(stream="loadcell", cutoff_hz=args.cutoff, order=args.order,
                            mean_window=args.mean_window or 1, mean_window_s=window_s)
    except PipelineError as err:
        raise ThrustFitError(None, err.message, key=err.key) from err
    units_given = args.force_unit
    if kind == "filtered":
        if units_given not in (None, "N"):
            raise ThrustFitError(source, "a filtered load-cell table is in N; --force-unit "
                                         "applies to raw logs and tables of points")
        series = series_from_table(df, source=source, neutral_pwm_us=neutral,
                                   thrust_column=args.force_column or "thrust",
                                   pwm_column=args.pwm_column or "pwm", command=command)
    elif kind == "loadcell":
        if units_given not in (None, "N"):
            raise ThrustFitError(source, "an ingested load-cell table is in N; --force-unit "
                                         "applies to raw logs and tables of points")
        cells = [c for c in df.columns if str(c).startswith("cell_")]
        cal_ = LoadCellCalibration(cells=tuple(cells), units="N", time_column="t",
                                   pwm_column=args.pwm_column or "pwm", neutral_pwm_us=neutral,
                                   command_unit=command.unit,
                                   command_full_scale=command.full_scale,
                                   neutral_command=neutral)
        series = series_from_log(df, source=source, calibration=cal_, filter_params=filt,
                                 pwm_tolerance_us=fit.pwm_tolerance_us)
    else:
        if kind == "stand":
            cal_ = kind_log
        else:
            cal_ = _log_calibration(args, df, source, neutral, command, unit_from_name,
                                    cell_columns)
            if args.force_unit is None and cal_.units != "counts":
                notes += [n for n in (unit_note(cal_.cells, cal_.units, "--force-unit"),)
                          if n]
        series = series_from_log(df, source=source, calibration=cal_, filter_params=filt,
                                 pwm_tolerance_us=fit.pwm_tolerance_us)
    cal, plateaus, params, checks = _fit_series(series, fit, neutral, source, command.symbol)
    params = {"kind": kind, **params}
    if kind != "filtered":  # as applied: the window in seconds resolved at the log's rate
        params["filter"] = (((series.metadata or {}).get("filter") or {}).get("parameters")
                            or filt.as_dict())
    doc = fit_document(cal, plateaus=plateaus, vehicle=args.vehicle, source=source,
                       source_sha256=sha256_file(path), notes=(*series.notes, *notes),
                       extra=_with_checks(extra, checks))
    _write(args, doc, [source], params, mass)
    return 0


def _log_calibration(args: argparse.Namespace, df: Any, source: str, neutral: float,
                     command: CommandUnit, unit_from_name: Any, cell_columns: Any) -> Any:
    """The rig of a raw log from the options and the column names."""
    import re

    from pipeline.core.manifest import LoadCellCalibration

    if args.cells:
        cells = [c.strip() for c in args.cells.split(",") if c.strip()]
    else:
        cells = cell_columns(df.columns)
    if not cells:
        force = args.force_column
        if force is None:
            named = [c for c in map(str, df.columns)
                     if re.search(r"(?i)thrust|force|weight|load", c)]
            force = named[0] if len(named) == 1 else None
        if force is None:
            raise ThrustFitError(source, "no cell_1..cell_k columns and no single thrust, "
                                         "force or weight column; name them with --cells or "
                                         "--force-column")
        cells = [force]
    scale = _per_cell(args.cell_scale, len(cells), "scale")
    offset = _per_cell(args.cell_offset, len(cells), "offset_counts")
    if offset and not scale:
        raise ThrustFitError(None, "applies to raw counts; give --cell-scale too",
                             key="offset_counts")
    stated = {unit_from_name(c) for c in cells}
    if scale:
        units = "counts"
    elif args.force_unit is not None:
        units = args.force_unit
        _check_force_unit(cells, units, source)
    elif len(stated) == 1 and None not in stated:
        units = stated.pop()  # as the names state (weight[g] -> gf)
    elif stated - {None}:
        raise ThrustFitError(source, f"the cells {', '.join(cells)} state different units "
                                     f"or none; give --force-unit")
    else:
        units = "N"
    time_column = args.time_column if args.time_column in df.columns else None
    if time_column is None and args.sample_rate is None:
        raise ThrustFitError(source, f"no time column {args.time_column!r}; give it with "
                                     f"--time-column, or the log's rate with --sample-rate-hz")
    try:
        return LoadCellCalibration(
            cells=tuple(cells), units=units, scale=scale, offset=offset,
            time_column=time_column, sample_rate_hz=args.sample_rate or 200.0,
            pwm_column=args.pwm_column or "pwm", neutral_pwm_us=neutral,
            command_unit=command.unit, command_full_scale=command.full_scale,
            neutral_command=neutral)
    except PipelineError as err:
        raise ThrustFitError(None, err.message, key=err.key) from err


def _check_force_unit(columns: list[str], unit: str, source: str) -> None:
    """ThrustFitError when a force column's name states another unit than --force-unit."""
    message = unit_contradiction(columns, unit, f"--force-unit {unit}",
                                 "give --force-unit {unit}, or leave it out to read the unit "
                                 "the name states")
    if message is not None:
        raise ThrustFitError(source, message)


def _run_origins(campaign: Any, run: Any, args: argparse.Namespace) -> dict[str, Any]:
    """The manifest origins of the run's fit settings, by the stage's parameter names
    (FitOptions, PlateauSettings)."""
    fit = campaign.origins(run.name, "fit")
    out = dict(fit)
    for param, setting in (("min_duration_s", "min_dwell_s"), ("trim_start_s", "trim_s"),
                           ("trim_end_s", "trim_s")):
        if setting in fit:
            out[param] = fit[setting]
    loadcell = campaign.origins(run.name, "loadcell")
    if args.neutral is None and "neutral_pwm_us" in loadcell:
        out["neutral_pwm_us"] = loadcell["neutral_pwm_us"]
    if args.neutral is None and "neutral_command" in loadcell:
        out["neutral_pwm_us"] = loadcell["neutral_command"]
    filt = campaign.origins(run.name, "filter")
    if "mean_window_s" in filt:
        out["mean_window_s"] = filt["mean_window_s"]
    return out


def run_thrust_run(args: argparse.Namespace) -> int:
    from pipeline.core.errors import located
    from pipeline.core.manifest import load_run_campaign

    campaign, run = load_run_campaign(args.manifest, args.run)
    if run.kind != "thrust":
        raise ThrustFitError(campaign.manifest, f"run {run.name!r} is a {run.kind} run, not a "
                                                f"thrust run")
    try:
        with located(args.input, {**_run_origins(campaign, run, args),
                                  **_option_origins(args, args.input)}):
            return _run_thrust_run(args, campaign, run)
    except ThrustFitError as err:  # what the log holds: blame the raw log
        logs = [f for f in run.files if f.suffix.lower() == ".csv"] or list(run.files)
        if err.path != str(args.input) or err.key is not None or not logs:
            raise
        raise err.at(logs[0], f"{err.message} (fitted from {args.input}, named by "
                              f"runs.{run.name}.files)") from err


def _run_thrust_run(args: argparse.Namespace, campaign: Any, run: Any) -> int:
    from pipeline.core.io import read_table, sha256_file
    from pipeline.thrust.document import fit_document
    from pipeline.thrust.series import series_from_table, step_settle_s

    source = str(args.input)
    df = read_table(args.input)
    command = run.loadcell.command
    neutral = args.neutral if args.neutral is not None else run.loadcell.neutral
    series = series_from_table(df, source=source, neutral_pwm_us=neutral, schedule=run.pwm_schedule,
                               command=command)
    if series.settle_s == 0.0:  # no filter report in the table: the run's filter settings
        f = run.filter
        window = max(1, round(f.mean_window_s * series.sample_rate_hz))
        series = replace(series, settle_s=step_settle_s(
            series.sample_rate_hz, f.loadcell_cutoff_hz, f.order, window))
    fit = _fit(args, run.fit)
    if (args.pwm_tolerance is None and command.unit != "us"
            and "pwm_tolerance_us" not in campaign.origins(run.name, "fit")):
        fit = replace(fit, pwm_tolerance_us=command.tolerance)
    cal, plateaus, params, checks = _fit_series(series, fit, neutral, source, command.symbol)
    meta = series.metadata or {}
    extra = {"input_kind": "filtered",
             "loadcell": {k: meta.get(k) for k in ("rating_kg", "resolution_n", "neutral_pwm",
                                                   "units") if k in meta},
             "command": command.as_dict(neutral)}
    notes = list(series.notes)
    if "units" not in campaign.origins(run.name, "loadcell"):
        notes += [n for n in (unit_note(run.loadcell.cells, run.loadcell.units,
                                        f"runs.{run.name}.loadcell.units or loadcell.units"),)
                  if n]
    vehicle = args.vehicle or run.vehicle
    mass, vehicle_file, why = _vehicle_mass_kg(campaign, vehicle)
    if why:
        notes.append(why)
    doc = fit_document(cal, plateaus=plateaus, run=run.name, vehicle=vehicle,
                       source=source, source_sha256=sha256_file(args.input), notes=tuple(notes),
                       extra=_with_checks(extra, checks))
    inputs = [source, str(campaign.manifest), *([str(vehicle_file)] if vehicle_file else [])]
    _write(args, doc, inputs, {"run": run.name, **params}, mass)
    return 0


def _vehicle_mass_kg(campaign: Any, vehicle: str | None
                     ) -> tuple[float | None, Path | None, str | None]:
    """(mass kg, the file it was read from, why there is none) of a thrust run's vehicle:
    its parameter file's ``mass``, read alone so that a file written only to name the
    vehicle serves; the plausibility check against the vehicle's weight needs nothing else."""
    import tomllib

    v = campaign.vehicles.get(vehicle) if vehicle else None
    if v is None:
        return None, None, None
    skip = "the fit is not checked against the vehicle's weight"
    try:
        mass = tomllib.loads(Path(v.params).read_text(encoding="utf-8")).get("mass")
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
        return None, None, f"vehicle {vehicle!r}: {v.params} is not readable TOML; {skip}"
    if isinstance(mass, bool) or not isinstance(mass, (int, float)) or not mass > 0:
        return None, Path(v.params), (f"vehicle {vehicle!r}: {v.params} states no positive "
                                      f"mass; {skip}")
    return float(mass), Path(v.params), None


def run_thrust_figure(args: argparse.Namespace) -> int:
    from pipeline.core.io import Provenance, read_json, write_bytes
    from pipeline.thrust.figure import figure_bytes, thrust_figure

    fmt = args.out.suffix.lstrip(".").lower()
    if fmt not in ("svg", "pdf", "png"):
        raise ThrustFitError(args.out, "figure must end in .svg, .pdf or .png")
    if args.label is not None and len(args.label) != len(args.fits):
        raise ThrustFitError("--label", f"give one label per fit ({len(args.fits)}), got "
                                        f"{len(args.label)}")
    items = []
    for i, path in enumerate(args.fits):
        doc = read_json(path, "thrust_fit")
        for key in ("K_L", "K_Q", "neutral_pwm", "residuals"):
            if key not in doc:
                raise ThrustFitError(path, f"not a thrust-fit document (no {key!r}); make it "
                                           f"with reconflab thrust")
        label = (args.label[i] if args.label else
                 doc.get("vehicle") or doc.get("run") or path.stem)
        items.append((label, doc))
    blob = figure_bytes(thrust_figure(items, title=args.title), fmt)
    write_bytes(args.out, blob, Provenance("thrust", tuple(str(p) for p in args.fits),
                                           {"labels": [lab for lab, _ in items],
                                            "title": args.title}))
    return 0
