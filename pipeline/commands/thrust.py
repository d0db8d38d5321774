"""``reconflab thrust`` and ``reconflab thrust-run``: the thruster calibration stage.

``thrust LOG_OR_TABLE --out fit.json`` fits one input: a filtered load-cell table (the
filter stage's output), an ingested but unfiltered one, a raw load-cell CSV log (ingested
and filtered here with the pipeline's stages), or a table of (PWM, thrust) points such
as a manufacturer's chart. ``thrust-run MANIFEST RUN --in LOADCELL_FILTERED --out FIT``
is what make calls per thrust run. Both write the thrust-fit JSON of docs/formats.md.
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path
from typing import Any

from pipeline.core.errors import PipelineError, ThrustFitError
from pipeline.core.manifest import (
    DEADBAND_FORMS,
    OFFSET_MODES,
    REVERSE_MODES,
    ThrustFitSettings,
)

KINDS = ("auto", "filtered", "loadcell", "log", "table")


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
    "scale": ("--cell-scale", "cell_scale"),
    "offset_counts": ("--cell-offset", "cell_offset"),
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
    g.add_argument("--neutral-pwm-us", "--neutral", dest="neutral", type=float, default=None,
                   help=f"neutral PWM, us (default: {neutral_default})")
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
                   help="PWM jitter within one plateau, us (default: 2)")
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
    g.add_argument("--force-unit", choices=("N", "kgf", "gf"),
                   help="unit of the force column (default: as its name states; N for logs)")
    g.add_argument("--time-column", default="t", help="time column of a log, s (default: t)")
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
    g.add_argument("--mean-window", type=int, default=500, help="moving-mean window, samples")
    _add_fit_options(p, "the table's metadata, else 1500", "the built-in defaults")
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
                      deadband_form=fit.deadband_form, weighted=fit.weighted, offset=offset)


def _fit_series(series: Any, fit: ThrustFitSettings, neutral: float, source: str
                ) -> tuple[Any, Any, dict[str, Any]]:
    from pipeline.thrust.fit import fit_calibration
    from pipeline.thrust.plateaus import detect_plateaus

    settings = _settings(fit, series.settle_s)
    plateaus = detect_plateaus(series.t, series.pwm, series.force, settings, source)
    cal = fit_calibration(plateaus.points(), _options(fit, neutral, True), source)
    params = {"plateaus": vars(settings), "fit": _fit_params(cal.options),
              "filter_settle_s": series.settle_s}
    return cal, plateaus, params


def _fit_params(opts: Any) -> dict[str, Any]:
    return {k: (list(v) if isinstance(v, tuple) else v) for k, v in vars(opts).items()}


def _write(args: argparse.Namespace, doc: dict[str, Any], inputs: list[str],
           params: dict[str, Any]) -> None:
    from pipeline.core.io import Provenance, write_bytes, write_json

    prov = Provenance("thrust", tuple(inputs), params)
    blob = None
    if args.figure is not None:
        from pipeline.thrust.figure import figure_bytes, thrust_figure

        fmt = args.figure.suffix.lstrip(".").lower()
        if fmt not in ("svg", "pdf", "png"):
            raise ThrustFitError(args.figure, "figure must end in .svg, .pdf or .png")
        label = doc.get("vehicle") or doc.get("run") or Path(str(doc["source"])).stem
        blob = figure_bytes(thrust_figure({label: doc}), fmt)
    write_json(args.out, doc, prov)
    if blob is not None:
        write_bytes(args.figure, blob, prov)


def _detect_kind(path: Path, args: argparse.Namespace) -> tuple[str, Any]:
    """(kind, table) of the input; see --kind."""
    import pandas as pd

    from pipeline.core.io import read_table

    if not path.exists():
        raise ThrustFitError(path, "file not found")
    if path.suffix == ".parquet":
        df = read_table(path)
    elif path.suffix == ".csv":
        try:
            df = read_table(path)
        except (ValueError, pd.errors.ParserError) as err:
            raise ThrustFitError(path, f"not a readable CSV file ({err})") from err
        df.columns = [str(c).strip() for c in df.columns]
    else:
        raise ThrustFitError(path, "expected a .csv or .parquet file")
    if df.empty:
        raise ThrustFitError(path, "no data rows")
    if args.kind != "auto":
        return args.kind, df
    if args.time_column not in df.columns:
        return "table", df
    stage = (df.attrs.get("provenance") or {}).get("stage")
    meta = df.attrs.get("metadata") or {}
    if stage == "filter" or "filter" in meta:
        return "filtered", df
    if stage == "ingest" or "tare" in meta:
        return "loadcell", df
    return "log", df


def run_thrust(args: argparse.Namespace) -> int:
    from pipeline.core.errors import located

    with located(args.input, _option_origins(args, args.input)):  # errors name no file
        return _run_thrust(args)


def _run_thrust(args: argparse.Namespace) -> int:
    from pipeline.core.io import sha256_file
    from pipeline.core.manifest import LoadCellCalibration
    from pipeline.filter.filtering import FilterParams
    from pipeline.thrust.document import fit_document
    from pipeline.thrust.fit import fit_calibration
    from pipeline.thrust.points import points_from_table
    from pipeline.thrust.series import cell_columns, series_from_log, series_from_table

    path: Path = args.input
    source = str(path)
    fit = _fit(args, ThrustFitSettings())
    kind, df = _detect_kind(path, args)
    meta = df.attrs.get("metadata") or {}
    neutral = args.neutral if args.neutral is not None else float(meta.get("neutral_pwm", 1500.0))
    extra: dict[str, Any] = {"input_kind": kind}
    if kind == "table":
        pts, cols = points_from_table(df, pwm_column=args.pwm_column,
                                      force_column=args.force_column,
                                      force_unit=args.force_unit, source=source)
        cal = fit_calibration(pts, _options(fit, neutral, False), source)
        extra["columns"] = cols
        doc = fit_document(cal, vehicle=args.vehicle, source=source,
                           source_sha256=sha256_file(path), extra=extra)
        params = {"kind": kind, "columns": cols, "fit": _fit_params(cal.options)}
        _write(args, doc, [source], params)
        return 0
    if args.force_unit not in (None, "N"):
        raise ThrustFitError(source, "load-cell records are in N; --force-unit applies to "
                                     "tables of points")
    filt = FilterParams(stream="loadcell", cutoff_hz=args.cutoff, order=args.order,
                        mean_window=args.mean_window)
    if kind == "filtered":
        series = series_from_table(df, source=source, neutral_pwm_us=neutral,
                                   thrust_column=args.force_column or "thrust",
                                   pwm_column=args.pwm_column or "pwm")
    elif kind == "loadcell":
        cells = [c for c in df.columns if str(c).startswith("cell_")]
        cal_ = LoadCellCalibration(cells=tuple(cells), units="N", time_column="t",
                                   pwm_column=args.pwm_column or "pwm", neutral_pwm_us=neutral)
        series = series_from_log(df, source=source, calibration=cal_, filter_params=filt,
                                 pwm_tolerance_us=fit.pwm_tolerance_us)
    else:
        cells = ([c.strip() for c in args.cells.split(",") if c.strip()] if args.cells
                 else cell_columns(df.columns))
        if not cells:
            force = args.force_column or ("thrust" if "thrust" in df.columns else None)
            if force is None:
                raise ThrustFitError(source, "no cell_1..cell_k columns and no thrust column; "
                                             "name them with --cells or --force-column")
            cells = [force]
        scale = _per_cell(args.cell_scale, len(cells), "scale")
        offset = _per_cell(args.cell_offset, len(cells), "offset_counts")
        if offset and not scale:
            raise ThrustFitError(None, "applies to raw counts; give --cell-scale too",
                                 key="offset_counts")
        cal_ = LoadCellCalibration(cells=tuple(cells), units="counts" if scale else "N",
                                   scale=scale, offset=offset, time_column=args.time_column,
                                   pwm_column=args.pwm_column or "pwm", neutral_pwm_us=neutral)
        series = series_from_log(df, source=source, calibration=cal_, filter_params=filt,
                                 pwm_tolerance_us=fit.pwm_tolerance_us)
    cal, plateaus, params = _fit_series(series, fit, neutral, source)
    params = {"kind": kind, **params}
    if kind != "filtered":
        params["filter"] = filt.as_dict()
    doc = fit_document(cal, plateaus=plateaus, vehicle=args.vehicle, source=source,
                       source_sha256=sha256_file(path), notes=series.notes, extra=extra)
    _write(args, doc, [source], params)
    return 0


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
    except ThrustFitError as err:  # what the log holds: blame the raw log (#15 item 5)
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
    neutral = args.neutral if args.neutral is not None else run.loadcell.neutral_pwm_us
    series = series_from_table(df, source=source, neutral_pwm_us=neutral, schedule=run.pwm_schedule)
    if series.settle_s == 0.0:  # no filter report in the table: the run's filter settings
        f = run.filter
        series = replace(series, settle_s=step_settle_s(
            series.sample_rate_hz, f.loadcell_cutoff_hz, f.order, f.mean_window))
    cal, plateaus, params = _fit_series(series, _fit(args, run.fit), neutral, source)
    meta = series.metadata or {}
    extra = {"input_kind": "filtered",
             "loadcell": {k: meta.get(k) for k in ("rating_kg", "resolution_n", "neutral_pwm")
                          if k in meta}}
    doc = fit_document(cal, plateaus=plateaus, run=run.name, vehicle=args.vehicle or run.vehicle,
                       source=source, source_sha256=sha256_file(args.input), notes=series.notes,
                       extra=extra)
    _write(args, doc, [source, str(campaign.manifest)], {"run": run.name, **params})
    return 0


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
        doc = read_json(path)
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
