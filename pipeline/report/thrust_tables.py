"""Thrust-fit tables (paper Table IV, plateaus, models compared, hysteresis) from thrust-fit
JSON documents (pipeline.thrust.document), read key by key with errors naming the file."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Literal, overload

from pipeline.compare.paper import PAPER_TABLE_IV
from pipeline.core.command import SYMBOLS, coefficient_units
from pipeline.core.errors import ReportError
from pipeline.report.table import Column, Table


@overload
def _num(doc: Mapping[str, Any], key: str, where: str,
         required: Literal[True] = True) -> float: ...
@overload
def _num(doc: Mapping[str, Any], key: str, where: str, required: bool) -> float | None: ...
def _num(doc: Mapping[str, Any], key: str, where: str, required: bool = True) -> float | None:
    """A number from a JSON document; a ReportError naming the file and key otherwise."""
    if key not in doc or doc[key] is None:
        if required:
            raise ReportError(where, f"missing number {key!r}; re-run the stage that writes it")
        return None
    v = doc[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ReportError(where, f"{key!r} must be a number, got {type(v).__name__}")
    return float(v)


def _pair(doc: Mapping[str, Any], key: str) -> tuple[float, float] | None:
    v = doc.get(key)
    if isinstance(v, (list, tuple)) and len(v) == 2 and all(
            isinstance(x, (int, float)) and not isinstance(x, bool) for x in v):
        return (float(v[0]), float(v[1]))
    return None


def _opt(doc: Mapping[str, Any], key: str) -> float | None:
    v = doc.get(key)
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else None


def fit_vehicle(fit: Mapping[str, Any]) -> str | None:
    """The vehicle a thrust fit measured, or None when its run names none (a thrust-stand
    campaign needs no vehicle)."""
    vehicle = fit.get("vehicle")
    return str(vehicle) if vehicle else None


def fits_per(fits: Mapping[str, Mapping[str, Any]]) -> str:
    """How a campaign's thrust fits are told apart in captions: ``"vehicle"`` when one names
    a vehicle, else ``"run"``."""
    return "vehicle" if any(fit_vehicle(doc) for doc in fits.values()) else "run"


def command_symbol(fit: Mapping[str, Any]) -> str:
    """The unit of a fit's command values as written beside them (``us`` when unstated)."""
    unit = str((fit.get("command") or {}).get("unit") or "us")
    return SYMBOLS.get(unit, unit)


def thrust_fit_table(fits: Mapping[str, Mapping[str, Any]],
                     where: Mapping[str, str] | None = None, paper: bool = True) -> Table:
    """Table IV per vehicle: K_L, K_Q with standard errors and 95 % intervals, R^2, RMSE.

    When no fit names a vehicle (a thrust-stand campaign) the table has no vehicle column
    and is captioned per run.

    Args:
        fits: thrust run name -> thrust_fit.json document.
        where: run name -> file name for error messages.
        paper: add the paper's Table IV as a reference row.
    """
    where = where or {}
    # the command unit of the fits (docs/formats.md): K_L in N/<unit>, K_Q in N/<unit>^2
    units = {str((doc.get("command") or {}).get("unit") or "us") for doc in fits.values()} or {"us"}
    unit = units.pop() if len(units) == 1 else None
    lin, quad = coefficient_units(unit) if unit else ("N/unit", "N/unit^2")
    tex = {"us": r"\si{\micro s}", "percent": r"\%"}.get(unit or "", unit or "unit")
    paper = paper and unit == "us"  # the paper's K_L, K_Q are per microsecond
    cols: tuple[Column, ...] = (
        Column("vehicle", "Vehicle", fmt="text"),
        Column("run", "Run", fmt="text"),
        Column("K_L", "K_L", lin, latex=rf"$K_L$ (N/{tex})"),
        Column("K_L_se", "SE(K_L)", lin, digits=2, latex=r"SE"),
        Column("K_L_ci95", "K_L 95 % CI", lin, fmt="interval", digits=4,
               latex=r"95\,\% CI"),
        Column("K_Q", "K_Q", quad, latex=rf"$K_Q$ (N/{tex}$^2$)"),
        Column("K_Q_se", "SE(K_Q)", quad, digits=2, latex=r"SE"),
        Column("K_Q_ci95", "K_Q 95 % CI", quad, fmt="interval", digits=4,
               latex=r"95\,\% CI"),
        Column("R2", "R²", fmt="fixed", digits=4, latex=r"$R^2$"),
        Column("rmse", "RMSE", "N", digits=3),
        Column("plateaus", "Plateaus", fmt="int", latex="$n$"),
        Column("preferred", "Preferred model", fmt="text"),
    )
    rows: list[tuple[Any, ...]] = []
    for run, doc in sorted(fits.items(), key=lambda kv: (fit_vehicle(kv[1]) or "", kv[0])):
        src = where.get(run, run)
        plateaus = doc.get("plateaus")
        rows.append((
            fit_vehicle(doc), run,
            _num(doc, "K_L", src), _num(doc, "K_L_se", src, False), _pair(doc, "K_L_ci95"),
            _num(doc, "K_Q", src), _num(doc, "K_Q_se", src, False), _pair(doc, "K_Q_ci95"),
            _num(doc, "R2", src), _num(doc, "rmse", src, False),
            len(plateaus) if isinstance(plateaus, list) else None,
            doc.get("preferred"),
        ))
        rev = doc.get("reverse")
        if isinstance(rev, Mapping):
            rsrc = f"{src}: reverse"
            rows.append((
                fit_vehicle(doc), f"{run} (reverse, n < 0)",
                _num(rev, "K_L", rsrc), _num(rev, "K_L_se", rsrc, False), _pair(rev, "K_L_ci95"),
                _num(rev, "K_Q", rsrc), _num(rev, "K_Q_se", rsrc, False), _pair(rev, "K_Q_ci95"),
                _num(rev, "R2", rsrc), _num(rev, "rmse", rsrc, False), None, None,
            ))
    emphasis = set()
    if paper:
        emphasis.add(len(rows))
        rows.append(("paper (Table IV)", "", PAPER_TABLE_IV["K_L"], None, None,
                     PAPER_TABLE_IV["K_Q"], None, None, PAPER_TABLE_IV["R2"], None, None,
                     "K_L n + K_Q |n| n"))
    notes: tuple[str, ...] = (
        "f = K_L n + K_Q |n| n with n = PWM − neutral (paper eq. 34); CI: 95 % interval.",)
    if unit != "us":
        notes += (f"Commands in {unit or 'different units per run'} (the runs' command_unit): "
                  f"K_L in {lin}, K_Q in {quad}; the paper's values (N/us) are not shown.",)
    for run, doc in sorted(fits.items()):
        notes += tuple(f"{run}: {w}" for w in doc.get("warnings") or () if isinstance(w, str))
    if fits_per(fits) == "run":  # no vehicle named: nothing to say in that column
        cols = cols[1:]
        rows = [(r[1] or r[0], *r[2:]) for r in rows]  # the paper's row: its name as the run
    return Table("thrust_fits", f"Thrust fits per {fits_per(fits)} (cf. Table IV)", cols,
                 tuple(rows), notes, frozenset(emphasis))


def figure_table(fits: Mapping[str, Mapping[str, Any]], table_id: str = "thrust-figure"
                 ) -> Table:
    """The thrust figure's data (its CSV): plateau means with their 95 % half-widths and
    the fitted curves with their bands, per label, in the command's unit and N."""
    from pipeline.thrust.figure import figure_data

    symbol = next((command_symbol(f) for f in fits.values()), "us")
    cols = (Column("label", "Fit", fmt="text"), Column("kind", "Drawn as", fmt="text"),
            Column("command", "Command", symbol, digits=7),
            Column("thrust", "Thrust", "N", digits=6),
            Column("half95", "95 % half-width", "N", digits=4))
    return Table(table_id, "Thrust against command, as drawn", cols,
                 tuple(figure_data(fits)),
                 notes=("plateau: mean of a plateau with its 95 % error bar; fit: the fitted "
                        "curve (every 50th grid point of the drawn line) with its 95 % band; "
                        "prediction band: the 95 % interval of a new plateau (the rig's "
                        "plateau-to-plateau variance and a plateau's sensor noise included); "
                        "held out: a level left out of the fit, measured and predicted with "
                        "its 95 % prediction interval",))


def plateau_table(fit: Mapping[str, Any], source: str) -> Table:
    """The PWM plateaus of a thrust fit: mean, spread, standard error, samples, residual."""
    plateaus = fit.get("plateaus") or []
    if not isinstance(plateaus, list):
        raise ReportError(source, "'plateaus' must be a list of objects")
    by_point: dict[int, Any] = {}  # plateau index or PWM -> its residual record
    by_pwm: dict[float, Any] = {}
    for r in fit.get("residuals") or []:
        if isinstance(r, Mapping) and "residual" in r:
            if isinstance(r.get("point"), int):
                by_point[r["point"]] = r.get("residual")
            if isinstance(r.get("pwm"), (int, float)):
                by_pwm.setdefault(float(r["pwm"]), r.get("residual"))
    sym = command_symbol(fit)
    cols = (
        Column("pwm", "PWM", sym, fmt="fixed", digits=1),
        Column("n", "n = PWM − neutral", sym, fmt="fixed", digits=1),
        Column("mean", "Mean thrust", "N"),
        Column("std", "Std", "N", digits=3),
        Column("se", "SE", "N", digits=3),
        Column("samples", "Samples", fmt="int"),
        Column("direction", "Direction", fmt="text"),
        Column("used", "Used", fmt="bool"),
        Column("residual", "Residual", "N", digits=3),
    )
    neutral = _num(fit, "neutral_pwm", source, False)
    neutral = 1500.0 if neutral is None else neutral
    rows = []
    for i, p in enumerate(plateaus):
        if not isinstance(p, Mapping):
            raise ReportError(source, f"plateaus[{i}] must be an object")
        where = f"{source}: plateaus[{i}]"
        pwm = _num(p, "pwm", where)
        idx = p.get("index")
        res = by_point.get(idx) if isinstance(idx, int) and idx in by_point else by_pwm.get(pwm)
        rows.append((pwm, pwm - neutral, _num(p, "mean", where), _num(p, "std", where, False),
                     _num(p, "se", where, False), _num(p, "samples", where, False),
                     p.get("direction"), bool(p.get("used", True)), res))
    return Table("plateaus", "PWM plateaus of the load-cell log", cols, tuple(rows),
                 ("Mean of each plateau after the Butterworth and moving-mean filters; "
                  "Used = NO: left out of the fit.",))


def alternatives_table(fit: Mapping[str, Any]) -> Table | None:
    """The thrust models compared (AIC, R^2, RMSE), or None when the fit has none."""
    alts = fit.get("alternatives")
    if not isinstance(alts, Mapping) or not alts:
        return None
    preferred = fit.get("preferred")
    cols = (Column("model", "Model", fmt="text"), Column("aic", "AIC", fmt="fixed", digits=2),
            Column("R2", "R²", fmt="fixed", digits=4), Column("rmse", "RMSE", "N", digits=3),
            Column("preferred", "Preferred", fmt="text"))
    rows = tuple((name, _opt(a, "aic"), _opt(a, "R2"), _opt(a, "rmse"),
                  "preferred" if name == preferred else "")
                 for name, a in alts.items() if isinstance(a, Mapping))
    return Table("thrust_models", "Thrust models compared", cols, rows,
                 ("Lower AIC is better; eq. 33 is K |n| n, eq. 34 is K_L n + K_Q |n| n.",))


def hysteresis_table(fit: Mapping[str, Any]) -> Table | None:
    """Up/down staircase differences per PWM, or None when the log went one way only."""
    hyst = fit.get("hysteresis")
    if not isinstance(hyst, list) or not hyst:
        return None
    cols = (Column("pwm", "PWM", command_symbol(fit), fmt="fixed", digits=1),
            Column("up", "Up", "N"),
            Column("down", "Down", "N"), Column("difference", "Difference", "N", digits=3))
    rows = tuple((_opt(h, "pwm"), _opt(h, "up"), _opt(h, "down"), _opt(h, "difference"))
                 for h in hyst if isinstance(h, Mapping))
    return Table("hysteresis", "Hysteresis between up and down steps", cols, rows)


def variance_table(fit: Mapping[str, Any]) -> Table | None:
    """The rig's plateau-to-plateau variance component beside the sensor noise, per branch
    (form, tau with its 95 % profile interval, the share of the plateaus' scatter that is
    the rig), or None when the fit has none (unweighted)."""
    branches = [("both" if not fit.get("reverse") else "forward", fit)]
    if isinstance(fit.get("reverse"), Mapping):
        branches.append(("reverse", fit["reverse"]))
    rows = []
    for name, b in branches:
        vc = b.get("variance_component")
        if not isinstance(vc, Mapping):
            continue
        ci = _pair(vc, "tau_ci95")
        unit = {"constant": "N", "proportional": "% of the force"}.get(str(vc.get("form")), "")
        scale = 100.0 if vc.get("form") == "proportional" else 1.0
        tau = _opt(vc, "tau")
        lo_hi = (vc.get("tau_ci95") or [None, None]) if ci is None else ci
        lo = lo_hi[0] * scale if isinstance(lo_hi[0], (int, float)) else None
        hi = lo_hi[1] * scale if isinstance(lo_hi[1], (int, float)) else None
        share = _opt(vc, "rig_share")
        df = vc.get("df")
        df = df if isinstance(df, Mapping) else {}
        rows.append((name, str(vc.get("form", "")),
                     None if tau is None else tau * scale, unit,
                     (lo, hi) if lo is not None and hi is not None else None,
                     None if share is None else 100.0 * share,
                     _opt(df, "K_L"), _opt(df, "K_Q"), _opt(b, "chi2_red")))
    if not rows:
        return None
    cols = (Column("branch", "Curve", fmt="text"), Column("form", "Form", fmt="text"),
            Column("tau", "τ", digits=3), Column("tau_unit", "τ in", fmt="text"),
            Column("tau_ci95", "τ 95 % CI", fmt="interval", digits=3),
            Column("rig_share", "Rig share of the scatter", "%", fmt="fixed", digits=1),
            Column("df_K_L", "df K_L", fmt="fixed", digits=1),
            Column("df_K_Q", "df K_Q", fmt="fixed", digits=1),
            Column("chi2_red", "χ²/dof", fmt="fixed", digits=2))
    return Table("thrust_variance", "Plateau-to-plateau variance of the rig", cols,
                 tuple(rows),
                 ("Each plateau mean's variance is its own sensor se² plus the rig's τ² "
                  "(constant) or (τ f)² (proportional to the force), τ estimated by REML; "
                  "rig share: the mean over plateaus of τ²g / (se² + τ²g). K_L and K_Q and "
                  "their intervals use these variances (Student's t on the df shown).",))


def holdout_table(fit: Mapping[str, Any]) -> Table | None:
    """The held-out level: measured, predicted with its 95 % prediction interval, inside or
    not; None when no level was held out."""
    held = fit.get("holdout")
    if not isinstance(held, Mapping) or not held.get("points"):
        return None
    cols = (Column("pwm", "PWM", command_symbol(fit), fmt="fixed", digits=1),
            Column("measured", "Measured", "N"), Column("predicted", "Predicted", "N"),
            Column("pi95", "95 % prediction interval", "N", fmt="interval", digits=4),
            Column("inside", "Inside", fmt="bool"))
    rows = tuple((_opt(h, "pwm"), _opt(h, "measured"), _opt(h, "predicted"),
                  _pair(h, "pi95"), bool(h.get("inside")))
                 for h in held["points"] if isinstance(h, Mapping))
    return Table("thrust_holdout", "Held-out level, predicted", cols, rows,
                 ("The level's plateaus were left out of the fit (holdout_pwm_us) and "
                  "predicted: curve + the rig's component + the plateau's own se.",))
