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
from pathlib import Path
from typing import TYPE_CHECKING, Any

from pipeline.core.command import COMMAND_UNITS
from pipeline.core.errors import Origin, ThrustFitError, located
from pipeline.core.forceunits import FORCE_UNITS
from pipeline.core.manifest import DEADBAND_FORMS, OFFSET_MODES, OUTLIER_ACTIONS, REVERSE_MODES
from pipeline.thrust.request import KINDS, FileRequest

if TYPE_CHECKING:  # the stage (pandas, scipy) loads when a command runs, not with the CLI
    from pipeline.thrust.output import FitOutput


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


def _numbers(text: str | None, key: str) -> tuple[float, ...]:
    """``1.5,2`` as numbers (one per cell, or one for all); none when not given."""
    if not text:
        return ()
    try:
        return tuple(float(v) for v in text.split(","))
    except ValueError:
        raise ThrustFitError(None, "expected numbers separated by commas", key=key) from None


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


def _option_origins(args: argparse.Namespace, path: Path) -> dict[str, Origin]:
    """The settings given as options, as Origins (``--pwm-range-us = "1700"``) on ``path``,
    so that an error names the option and its value."""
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


def _given(args: argparse.Namespace) -> dict[str, Any]:
    """The fit settings given on the command line (ThrustFitSettings field -> value); the
    stage puts them over its defaults and checks them."""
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
    return {k: v for k, v in given.items() if v is not None}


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



def _request(args: argparse.Namespace) -> FileRequest:
    """What the options say about the input of ``reconflab thrust``."""
    cells = [c.strip() for c in args.cells.split(",") if c.strip()] if args.cells else None
    return FileRequest(
        kind=args.kind, pwm_column=args.pwm_column, force_column=args.force_column,
        force_unit=args.force_unit, time_column=args.time_column,
        sample_rate_hz=args.sample_rate, command_unit=args.command_unit,
        command_full_scale=args.command_full_scale,
        cells=None if cells is None else tuple(cells),
        cell_scale=_numbers(args.cell_scale, "scale"),
        cell_offset=_numbers(args.cell_offset, "offset_counts"),
        cutoff_hz=args.cutoff, order=args.order, mean_window=args.mean_window,
        mean_window_s=args.mean_window_s, neutral=args.neutral, vehicle=args.vehicle,
        vehicle_mass_kg=args.vehicle_mass_kg)


def _write(args: argparse.Namespace, out: FitOutput) -> None:
    """Write the fit, and its figure when asked (the figure's name checked first)."""
    from pipeline.core.io import Provenance, write_bytes, write_json

    prov = Provenance("thrust", out.inputs, out.parameters)
    blob = None
    if args.figure is not None:
        from pipeline.thrust.figure import figure_bytes, thrust_figure

        fmt = args.figure.suffix.lstrip(".").lower()
        if fmt not in ("svg", "pdf", "png"):
            raise ThrustFitError(args.figure, "figure must end in .svg, .pdf or .png")
        doc = out.document
        label = doc.get("vehicle") or doc.get("run") or Path(str(doc["source"])).stem
        blob = figure_bytes(thrust_figure({label: doc}), fmt)
    write_json(args.out, out.document, prov, kind="thrust_fit")
    if blob is not None:
        write_bytes(args.figure, blob, prov)


def run_thrust(args: argparse.Namespace) -> int:
    from pipeline.thrust.from_file import fit_file

    origins = _option_origins(args, args.input)
    if "mean_window" in origins:  # the old spelling, in samples
        origins["mean_window_s"] = origins["mean_window"]
    with located(args.input, origins):  # errors name no file
        out = fit_file(args.input, _request(args), _given(args))
        _write(args, out)
    return 0


def run_thrust_run(args: argparse.Namespace) -> int:
    from pipeline.thrust.from_run import fit_run

    origins = _option_origins(args, args.input)
    with located(args.input, origins):  # a bad option names itself
        given = _given(args)
    _write(args, fit_run(args.manifest, args.run, args.input, given, origins,
                         neutral=args.neutral, vehicle=args.vehicle))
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
