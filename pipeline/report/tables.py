"""Report tables as data: the MSE table (paper Table II), thrust fits (Table IV), module
parameters (Tables I and III) and the per-run metrics.

A :class:`Table` holds raw values (floats, ints, strings, None); formatting for HTML,
CSV and LaTeX happens at the edges (:meth:`Table.cells`, :meth:`Table.to_csv`,
:mod:`pipeline.report.latex`), so every rendering shows the same numbers. Builders are
pure functions over the parsed JSON documents and parameter mappings.
"""

from __future__ import annotations

import csv
import io
import math
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from pipeline.core.errors import ReportError

#: The paper's Table II: MSE between simulation and data for its five hydrostatic runs.
PAPER_TABLE_II: tuple[float, ...] = (0.002, 0.0042, 0.0038, 0.0154, 0.0064)
#: The paper's Table IV: least-squares fit of eq. (34), K_L in N/us, K_Q in N/us^2.
PAPER_TABLE_IV: Mapping[str, float] = {"K_L": 3.123e-2, "K_Q": 2.52e-4, "R2": 0.992}

FORMATS = ("sig", "fixed", "int", "text", "interval", "bool", "sci")


@dataclass(frozen=True)
class Column:
    """One column of a table.

    Attributes:
        key: machine name (CSV header stem).
        label: header text shown in HTML.
        unit: physical unit shown in headers ("" for none).
        fmt: ``sig`` (significant digits), ``fixed`` (decimals), ``sci`` (always
            scientific), ``int``, ``text``, ``interval`` (a pair), ``bool`` (yes/no).
        digits: significant digits (``sig``, ``sci``) or decimals (``fixed``).
        latex: header for LaTeX (math allowed); defaults to the escaped label.
    """

    key: str
    label: str
    unit: str = ""
    fmt: str = "sig"
    digits: int = 4
    latex: str | None = None

    def __post_init__(self) -> None:
        if self.fmt not in FORMATS:
            raise ValueError(f"Column {self.key!r}: fmt must be one of {FORMATS}, not {self.fmt!r}")
        if self.digits < 0:
            raise ValueError(f"Column {self.key!r}: digits must be >= 0, got {self.digits}")

    @property
    def header(self) -> str:
        """The header text with its unit, e.g. ``MSE (rad²)``."""
        return f"{self.label} ({pretty_unit(self.unit)})" if self.unit else self.label

    @property
    def numeric(self) -> bool:
        return self.fmt in ("sig", "fixed", "int", "sci")


@dataclass(frozen=True)
class Table:
    """A titled table of raw values.

    Attributes:
        id: a short identifier (HTML anchor, CSV and LaTeX file stem).
        title: caption shown above the table.
        columns: the columns.
        rows: one tuple of raw values per row, as many as columns.
        notes: remarks shown under the table (units, where numbers come from).
        emphasis: indices of rows shown as summary rows (mean, spread, reference).
    """

    id: str
    title: str
    columns: tuple[Column, ...]
    rows: tuple[tuple[Any, ...], ...]
    notes: tuple[str, ...] = ()
    emphasis: frozenset[int] = field(default_factory=frozenset)

    def __post_init__(self) -> None:
        for i, row in enumerate(self.rows):
            if len(row) != len(self.columns):
                raise ValueError(
                    f"Table {self.id!r}: row {i} has {len(row)} values for "
                    f"{len(self.columns)} columns"
                )

    def cells(self) -> list[list[Cell]]:
        """The formatted cells, row by row."""
        return [[Cell.of(c, v) for c, v in zip(self.columns, row, strict=True)]
                for row in self.rows]

    def column(self, key: str) -> list[Any]:
        """The raw values of one column."""
        idx = [c.key for c in self.columns].index(key)
        return [row[idx] for row in self.rows]

    def to_csv(self) -> str:
        """CSV text: headers with units, numbers at full precision (``repr``)."""
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow([c.header for c in self.columns])
        for row in self.rows:
            w.writerow([_csv_value(v) for v in row])
        return buf.getvalue()


@dataclass(frozen=True)
class Cell:
    """A formatted cell: display text plus the raw value for machines (``data-value``)."""

    text: str
    raw: str
    numeric: bool

    @classmethod
    def of(cls, column: Column, value: Any) -> Cell:
        return cls(format_value(value, column), _csv_value(value), column.numeric)


def _csv_value(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ""
    if isinstance(v, (tuple, list)):
        return " ".join(_csv_value(x) for x in v)
    return str(v)


def pretty_unit(unit: str) -> str:
    """``rad^2`` -> ``rad²``, ``N/us^2`` -> ``N/µs²``: units as printed in reports."""
    out = unit.replace("^2", "²").replace("^3", "³")
    return re.sub(r"\bus\b", "µs", out)


_SUPERSCRIPT = str.maketrans("0123456789-", "⁰¹²³⁴⁵⁶⁷⁸⁹⁻")


def format_number(v: float, fmt: str = "sig", digits: int = 4) -> str:
    """Human format of a number: ``0.0042``, ``3.123×10⁻²``; ``–`` for missing."""
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "–"
    if fmt == "int":
        return f"{round(v):d}"
    if fmt == "fixed":
        return f"{v:.{digits}f}"
    text = f"{v:.{digits}e}" if fmt == "sci" else f"{v:.{digits}g}"
    if "e" not in text:
        return text
    mant, exp = text.split("e")
    if fmt == "sci":
        mant = mant.rstrip("0").rstrip(".") if "." in mant else mant
    return f"{mant}×10{str(int(exp)).translate(_SUPERSCRIPT)}"


def format_value(v: Any, column: Column) -> str:
    """Display text of a raw value in a column."""
    if v is None:
        return "–"
    if column.fmt == "text":
        return str(v)
    if column.fmt == "bool":
        return "yes" if v else "NO"
    if column.fmt == "interval":
        lo, hi = v
        d = column.digits
        return f"[{format_number(lo, 'sig', d)}, {format_number(hi, 'sig', d)}]"
    if isinstance(v, str):
        return v
    return format_number(float(v), column.fmt, column.digits)


# --- reading the JSON documents ---------------------------------------------------------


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


def _map(doc: Mapping[str, Any], key: str, where: str, required: bool = False) -> Mapping[str, Any]:
    v = doc.get(key)
    if v is None:
        if required:
            raise ReportError(where, f"missing table {key!r}; re-run the stage that writes it")
        return {}
    if not isinstance(v, Mapping):
        raise ReportError(where, f"{key!r} must be a JSON object, got {type(v).__name__}")
    return v


def _pair(doc: Mapping[str, Any], key: str) -> tuple[float, float] | None:
    v = doc.get(key)
    if isinstance(v, (list, tuple)) and len(v) == 2 and all(
            isinstance(x, (int, float)) and not isinstance(x, bool) for x in v):
        return (float(v[0]), float(v[1]))
    return None


# --- the MSE table (Table II) -----------------------------------------------------------


@dataclass(frozen=True)
class MseEntry:
    """One run's MSE figures (from its comparison.json).

    Attributes:
        run: the run name (free text).
        kind: hydrostatic or hydrodynamic.
        primary: the campaign metric (see ``metric`` of summary.json), e.g. rad^2.
        position_m2: mean position MSE, m^2.
        angle_rad2: mean Euler-angle MSE, rad^2.
    """

    run: str
    kind: str
    primary: float | None
    position_m2: float | None
    angle_rad2: float | None


def mse_entries(comparisons: Mapping[str, Mapping[str, Any]],
                where: Mapping[str, str]) -> list[MseEntry]:
    """Per-run MSE figures from comparison documents (run name -> document)."""
    out = []
    for name, doc in comparisons.items():
        src = where.get(name, name)
        mse = _map(doc, "mse", src, required=True)
        out.append(MseEntry(
            run=name, kind=str(doc.get("kind", "")),
            primary=_num(mse, "primary", f"{src}: mse", required=False),
            position_m2=_num(mse, "position_m2", f"{src}: mse", required=False),
            angle_rad2=_num(mse, "angle_rad2", f"{src}: mse", required=False),
        ))
    return out


def spread(values: Sequence[float]) -> tuple[float | None, float | None]:
    """Mean and sample standard deviation (n - 1); None where undefined."""
    xs = [v for v in values if v is not None and math.isfinite(v)]
    if not xs:
        return None, None
    mean = math.fsum(xs) / len(xs)
    if len(xs) < 2:
        return mean, None
    var = math.fsum((x - mean) ** 2 for x in xs) / (len(xs) - 1)
    return mean, math.sqrt(var)


def _paper_values(summary: Mapping[str, Any], table: Mapping[str, Any],
                  source: str) -> list[float]:
    """The paper's Table II values: from the MSE table, the summary, or the constant."""
    paper = table.get("paper_table_ii")
    if paper is None:
        top = summary.get("paper_table_ii")
        paper = top.get("values") if isinstance(top, Mapping) else top
    if paper is None:
        return list(PAPER_TABLE_II)
    if not (isinstance(paper, list) and all(
            isinstance(x, (int, float)) and not isinstance(x, bool) for x in paper)):
        raise ReportError(source, "paper_table_ii must be a list of numbers")
    return [float(x) for x in paper]


def mse_table(summary: Mapping[str, Any], entries: Sequence[MseEntry],
              source: str = "summary.json", order: Sequence[str] = (),
              key: str = "mse_table", paper: bool = True, table_id: str = "mse",
              title: str = "Mean square error between simulation and data (cf. Table II)"
              ) -> Table:
    """Table II: the MSE of each compared run, mean and spread, beside the paper's values.

    The campaign metric and its runs come from summary.json's ``key`` table (``mse_table``:
    the free decays, rad^2; ``mse_table_hydrodynamic``: the thrust steps, m^2); the position
    and angle MSE from each run's comparison.json. The mean and spread rows are the mean and
    sample standard deviation (n - 1) over the runs; the summary's own mean and std are
    shown in the notes when they differ. Runs are listed in ``order`` (the manifest's).

    Args:
        paper: add the paper's Table II column (runs 1-5 beside this campaign's 1-5).
    """
    table = _map(summary, key, source, required=True)
    runs = _map(table, "runs", f"{source}: {key}", required=True)
    unit = str(table.get("unit", ""))
    metric = str(table.get("metric", "primary"))
    values_paper = _paper_values(summary, table, source) if paper else []
    by_name = {e.run: e for e in entries}
    cols = [
        Column("run", "Run", fmt="text"),
        Column("kind", "Kind", fmt="text"),
        Column("mse", f"MSE ({metric})", unit, latex=r"MSE"),
        Column("position_mse", "Position MSE", "m^2", latex=r"$e_p$ (m$^2$)"),
        Column("angle_mse", "Angle MSE", "rad^2", latex=r"$e_\Theta$ (rad$^2$)"),
    ]
    if paper:
        cols.append(Column("paper", "Paper Table II", unit, latex="Paper"))
    rows: list[tuple[Any, ...]] = []
    values: list[float] = []
    rank = {n: i for i, n in enumerate(order)}
    names = sorted(runs, key=lambda n: (rank.get(n, len(rank)), list(runs).index(n)))
    for i, name in enumerate(names):
        v = _num(runs, name, f"{source}: {key}.runs")
        values.append(v)
        e = by_name.get(name)
        row: tuple[Any, ...] = (name, e.kind if e else "", v,
                                e.position_m2 if e else None, e.angle_rad2 if e else None)
        if paper:
            row += (values_paper[i] if i < len(values_paper) else None,)
        rows.append(row)
    mean, std = spread(values)
    pos_mean, pos_std = spread([r[3] for r in rows])
    ang_mean, ang_std = spread([r[4] for r in rows])
    n = len(rows)
    mean_row: tuple[Any, ...] = ("mean", f"n = {n}", mean, pos_mean, ang_mean)
    std_row: tuple[Any, ...] = ("spread (std, n−1)", "", std, pos_std, ang_std)
    if paper:
        pmean, pstd = spread(values_paper)
        mean_row += (pmean,)
        std_row += (pstd,)
    rows += [mean_row, std_row]
    definition = str(table.get("definition") or "")
    notes = [f"MSE: the metric {metric!r} of each run's comparison, in "
             f"{pretty_unit(unit) or 'its unit'}" + (f": {definition}." if definition else ".")]
    if paper:
        shown = ", ".join(format_number(x) for x in values_paper)
        notes.append(f"Paper Table II: the paper's hydrostatic runs ({shown}), shown beside "
                     f"runs 1-{len(values_paper)} for reference; its mean and spread are over "
                     "all of them.")
    s_mean, s_std = _num(table, "mean", source, False), _num(table, "std", source, False)
    if s_mean is not None and mean is not None and not math.isclose(s_mean, mean, rel_tol=1e-9):
        notes.append(f"summary.json states mean {format_number(s_mean)}.")
    if s_std is not None and std is not None and not math.isclose(s_std, std, rel_tol=1e-9):
        notes.append(f"summary.json states spread {format_number(s_std)} "
                     "(a different estimator).")
    return Table(table_id, title, tuple(cols), tuple(rows), tuple(notes),
                 frozenset({n, n + 1}))


def mse_table_wide(table: Table) -> Table:
    """Table II's own layout: runs as columns, this campaign and the paper as rows."""
    runs = table.rows[:-2]
    mean, std = table.rows[-2], table.rows[-1]
    unit = pretty_unit(table.columns[2].unit)
    cols = [Column("what", "Run", fmt="text")]
    cols += [Column(f"run{i + 1}", str(i + 1)) for i in range(len(runs))]
    cols += [Column("mean", "Mean", latex=r"$\mu$"), Column("std", "Spread", latex=r"$\sigma$")]
    ours = (f"This campaign ({unit})", *[r[2] for r in runs], mean[2], std[2])
    paper = (f"Paper, Table II ({unit})", *[r[5] for r in runs], mean[5], std[5])
    key = "; ".join(f"{i + 1} = {r[0]}" for i, r in enumerate(runs))
    notes = (f"Runs: {key}.", "Mean and spread (std, n−1) of the paper row are over its five "
             "runs.")
    return Table("mse_wide", "MSE in the layout of Table II", tuple(cols), (ours, paper), notes)


# --- thrust fits (Table IV) -------------------------------------------------------------


def thrust_fit_table(fits: Mapping[str, Mapping[str, Any]],
                     where: Mapping[str, str] | None = None, paper: bool = True) -> Table:
    """Table IV per vehicle: K_L, K_Q with standard errors and 95 % intervals, R^2, RMSE.

    Args:
        fits: thrust run name -> thrust_fit.json document.
        where: run name -> file name for error messages.
        paper: add the paper's Table IV as a reference row.
    """
    where = where or {}
    cols = (
        Column("vehicle", "Vehicle", fmt="text"),
        Column("run", "Run", fmt="text"),
        Column("K_L", "K_L", "N/us", latex=r"$K_L$ (N/\si{\micro s})"),
        Column("K_L_se", "SE(K_L)", "N/us", digits=2, latex=r"SE"),
        Column("K_L_ci95", "K_L 95 % CI", "N/us", fmt="interval", digits=4,
               latex=r"95\,\% CI"),
        Column("K_Q", "K_Q", "N/us^2", latex=r"$K_Q$ (N/\si{\micro s}$^2$)"),
        Column("K_Q_se", "SE(K_Q)", "N/us^2", digits=2, latex=r"SE"),
        Column("K_Q_ci95", "K_Q 95 % CI", "N/us^2", fmt="interval", digits=4,
               latex=r"95\,\% CI"),
        Column("R2", "R²", fmt="fixed", digits=4, latex=r"$R^2$"),
        Column("rmse", "RMSE", "N", digits=3),
        Column("plateaus", "Plateaus", fmt="int", latex="$n$"),
        Column("preferred", "Preferred model", fmt="text"),
    )
    rows: list[tuple[Any, ...]] = []
    for run, doc in sorted(fits.items(), key=lambda kv: (str(kv[1].get("vehicle", "")), kv[0])):
        src = where.get(run, run)
        plateaus = doc.get("plateaus")
        rows.append((
            str(doc.get("vehicle", "")), run,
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
                str(doc.get("vehicle", "")), f"{run} (reverse, n < 0)",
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
    notes = ("f = K_L n + K_Q |n| n with n = PWM − neutral (paper eq. 34); CI: 95 % interval.",)
    return Table("thrust_fits", "Thrust fits per vehicle (cf. Table IV)", cols, tuple(rows),
                 notes, frozenset(emphasis))


def plateau_table(fit: Mapping[str, Any], source: str) -> Table:
    """The PWM plateaus of a thrust fit: mean, spread, standard error, samples, residual."""
    plateaus = fit.get("plateaus") or []
    if not isinstance(plateaus, list):
        raise ReportError(source, "'plateaus' must be a list of objects")
    by_point, by_pwm = {}, {}
    for r in fit.get("residuals") or []:
        if isinstance(r, Mapping) and "residual" in r:
            if isinstance(r.get("point"), int):
                by_point[r["point"]] = r.get("residual")
            if isinstance(r.get("pwm"), (int, float)):
                by_pwm.setdefault(float(r["pwm"]), r.get("residual"))
    cols = (
        Column("pwm", "PWM", "us", fmt="fixed", digits=1),
        Column("n", "n = PWM − neutral", "us", fmt="fixed", digits=1),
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
    cols = (Column("pwm", "PWM", "us", fmt="fixed", digits=1), Column("up", "Up", "N"),
            Column("down", "Down", "N"), Column("difference", "Difference", "N", digits=3))
    rows = tuple((_opt(h, "pwm"), _opt(h, "up"), _opt(h, "down"), _opt(h, "difference"))
                 for h in hyst if isinstance(h, Mapping))
    return Table("hysteresis", "Hysteresis between up and down steps", cols, rows)


def _opt(doc: Mapping[str, Any], key: str) -> float | None:
    v = doc.get(key)
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else None


# --- module parameters (Tables I and III) -----------------------------------------------

#: (row key, symbol as text, LaTeX symbol, unit, getter path)
_DOF = ("u", "v", "w", "p", "q", "r")
_AXIS = ("X", "Y", "Z", "K", "M", "N")


def _param_rows() -> list[tuple[str, str, str, str]]:
    rows = []
    for a, d in zip(_AXIS, _DOF, strict=True):
        unit = "N s²/m²" if a in "XYZ" else "N m s²/rad²"
        rows.append((f"quadratic_damping.{a}_{d}{d}", f"{a}_|{d}|{d}", rf"${a}_{{|{d}|{d}}}$",
                     unit))
    for a, d in zip(_AXIS, _DOF, strict=True):
        unit = "N s/m" if a in "XYZ" else "N m s/rad"
        rows.append((f"linear_damping.{a}_{d}", f"{a}_{d}", rf"${a}_{{{d}}}$", unit))
    for i, (a, d) in enumerate(zip(_AXIS, _DOF, strict=True)):
        unit = "kg" if a in "XYZ" else "kg m²"
        rows.append((f"added_mass.{i}", f"{a}_{d}̇", rf"${a}_{{\dot{{{d}}}}}$", unit))
    for i, ax in enumerate("xyz"):
        rows.append((f"inertia.{i}", f"I_{ax}{ax}", rf"$I_{{{ax}{ax}}}$", "kg m²"))
    rows.append(("bg_z", "BG_z = z_b − z_g", r"$\overline{BG}_z$", "m"))
    rows.append(("mass", "m", "$m$", "kg"))
    rows.append(("weight", "W", "$W$", "N"))
    rows.append(("buoyancy", "B", "$B$", "N"))
    return rows


PARAMETER_ROWS = tuple(_param_rows())
GRAVITY = 9.80665


def _diag(value: Any, n: int, i: int, where: str) -> float:
    """Element i of a diagonal given as an n-vector or an n x n nested list."""
    if isinstance(value, list) and len(value) == n:
        item = value[i]
        if isinstance(item, list):
            if len(item) != n:
                raise ReportError(where, f"expected a {n}x{n} matrix")
            item = item[i]
        if isinstance(item, (int, float)) and not isinstance(item, bool):
            return float(item)
    raise ReportError(where, f"expected {n} numbers or a {n}x{n} matrix")


def parameter_value(params: Mapping[str, Any], key: str, where: str) -> float | None:
    """One parameter of a module parameter mapping (docs/formats.md, module file)."""
    if key.startswith(("quadratic_damping.", "linear_damping.")):
        group, name = key.split(".")
        return _opt(params.get(group) or {}, name)
    if key.startswith("added_mass."):
        return _diag(params["added_mass"], 6, int(key.split(".")[1]), f"{where}: added_mass") \
            if "added_mass" in params else None
    if key.startswith("inertia."):
        return _diag(params["inertia"], 3, int(key.split(".")[1]), f"{where}: inertia") \
            if "inertia" in params else None
    if key == "bg_z":
        rb, rg = params.get("r_b", [0.0, 0.0, 0.0]), params.get("r_g", [0.0, 0.0, 0.0])
        try:
            return float(rb[2]) - float(rg[2])
        except (TypeError, IndexError, ValueError) as err:
            raise ReportError(where, "r_b and r_g must be 3-vectors in m") from err
    if key == "mass":
        return _opt(params, "mass")
    if key == "weight":
        w = _opt(params, "weight")
        m = _opt(params, "mass")
        return w if w is not None else (m * GRAVITY if m is not None else None)
    if key == "buoyancy":
        b = _opt(params, "buoyancy")
        return b if b is not None else parameter_value(params, "weight", where)
    raise KeyError(key)


def parameter_table(sets: Mapping[str, Mapping[str, Any]], table_id: str, title: str,
                    where: Mapping[str, str] | None = None,
                    notes: Iterable[str] = ()) -> Table:
    """Module parameters as in Tables I and III: one row per parameter, one column per set.

    Args:
        sets: column name (vehicle or module) -> parsed module parameter mapping.
        table_id: the table's id.
        title: its caption.
        where: column name -> parameter file for error messages.
    """
    where = where or {}
    names = list(sets)
    cols = (Column("symbol", "Parameter", fmt="text"), Column("unit", "Unit", fmt="text"),
            *[Column(f"set{i}", n) for i, n in enumerate(names)])
    rows = []
    for key, symbol, _latex, unit in PARAMETER_ROWS:
        values = [parameter_value(sets[n], key, where.get(n, n)) for n in names]
        if all(v is None for v in values):
            continue
        rows.append((symbol, unit, *values))
    thrusters: dict[str, dict[str, Mapping[str, Any]]] = {}
    for n in names:
        for t in sets[n].get("thrusters") or []:
            if isinstance(t, Mapping):
                thrusters.setdefault(str(t.get("name", "?")), {})[n] = t
    for tname, by_set in thrusters.items():
        for label, key, unit in (("K_L", "K_L", "N/µs"), ("K_Q", "K_Q", "N/µs²")):
            vals = [_opt(by_set[m], key) if m in by_set else None for m in names]
            if any(v is not None for v in vals):
                rows.append((f"{tname}: {label}", unit, *vals))
    return Table(table_id, title, cols, tuple(rows), tuple(notes))


def latex_symbol(row_symbol: str) -> str | None:
    """The LaTeX symbol of a parameter row given its text symbol (for booktabs exports)."""
    for _key, symbol, latex, _unit in PARAMETER_ROWS:
        if symbol == row_symbol:
            return latex
    return None


# --- per-run metrics ---------------------------------------------------------------------


def channel_table(comparison: Mapping[str, Any], source: str) -> Table:
    """MSE and RMSE per channel (body.x ... body.yaw), with the angle RMSE in degrees too."""
    channels = _map(comparison, "channels", source, required=True)
    cols = (Column("channel", "Channel", fmt="text"), Column("unit", "Unit", fmt="text"),
            Column("mse", "MSE"), Column("rmse", "RMSE"),
            Column("rmse_deg", "RMSE", "deg", digits=3))
    rank = {c: i for i, c in enumerate(("x", "y", "z", "roll", "pitch", "yaw"))}

    def order(name: str) -> tuple[str, int, str]:
        body, _, ch = name.rpartition(".")
        return (body, rank.get(ch, len(rank)), ch)

    rows = []
    for name, ch in sorted(channels.items(), key=lambda kv: order(kv[0])):
        if not isinstance(ch, Mapping):
            raise ReportError(source, f"channels.{name} must be an object")
        unit = str(ch.get("unit", ""))
        rmse = _num(ch, "rmse", f"{source}: channels.{name}", False)
        mse = _num(ch, "mse", f"{source}: channels.{name}")
        deg = math.degrees(rmse) if (rmse is not None and unit == "rad") else None
        rows.append((name, f"{unit}²" if unit else "", mse, rmse, deg))
    return Table("channels", "Error per channel over the compared window", cols, tuple(rows),
                 ("MSE is in the channel's unit squared; RMSE in its unit.",))


def _channels_text(v: Any) -> str:
    if isinstance(v, (list, tuple)):
        return ", ".join(str(x) for x in v)
    return str(v) if v is not None else ""


def run_metrics_table(comparison: Mapping[str, Any], source: str) -> Table:
    """The run's headline numbers: primary MSE (and what it is), position and angle MSE,
    the compared window."""
    mse = _map(comparison, "mse", source, required=True)
    window = _map(comparison, "window", source)
    cols = (Column("metric", "Metric", fmt="text"), Column("value", "Value"),
            Column("unit", "Unit", fmt="text"), Column("what", "Definition", fmt="text"))
    unit = pretty_unit(str(mse.get("primary_unit", "")))
    rows: list[tuple[Any, ...]] = [
        ("primary MSE", _num(mse, "primary", f"{source}: mse", False), unit,
         str(mse.get("primary_definition") or _channels_text(mse.get("primary_channels")))),
        ("position MSE", _num(mse, "position_m2", f"{source}: mse", False), "m²",
         "mean of the position-channel MSEs"),
        ("angle MSE", _num(mse, "angle_rad2", f"{source}: mse", False), "rad²",
         "mean of the Euler-angle-channel MSEs"),
    ]
    if mse.get("primary_channels"):
        rows.append(("primary channels", None, "", _channels_text(mse.get("primary_channels"))))
    if window:
        wunit = str(window.get("unit", "s"))
        ref = str(window.get("reference", ""))
        rows.append(("window start", _opt(window, "start"), wunit, f"after the {ref}"))
        rows.append(("window end", _opt(window, "end"), wunit, f"after the {ref}"))
        if _opt(window, "samples") is not None:
            rows.append(("samples compared", _opt(window, "samples"), "",
                         str(window.get("time_base", ""))))
    return Table("metrics", "Run metrics", cols, tuple(rows))


def warnings_of(comparison: Mapping[str, Any]) -> list[str]:
    """The comparison's warnings (and its time alignment's), de-duplicated, in order."""
    out: list[str] = []
    for block in (comparison, comparison.get("time_alignment") or {}):
        ws = block.get("warnings") if isinstance(block, Mapping) else None
        if isinstance(ws, list):
            out.extend(str(w) for w in ws)
    return list(dict.fromkeys(out))


def _vec(v: Any, digits: int = 4) -> str | None:
    if isinstance(v, (list, tuple)) and v and all(
            isinstance(x, (int, float)) and not isinstance(x, bool) for x in v):
        return ", ".join(format_number(float(x), "sig", digits) for x in v)
    return None


def _scalar(v: Any) -> str | None:
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, (int, float)):
        return format_number(float(v))
    if isinstance(v, str):
        return v
    return None


def alignment_table(comparison: Mapping[str, Any], source: str) -> Table:
    """The release/onset (time) and tracking-to-model (frame) alignment that were applied."""
    ta = _map(comparison, "time_alignment", source)
    fa = _map(comparison, "frame_alignment", source)
    cols = (Column("item", "Alignment", fmt="text"), Column("value", "Value", fmt="text"),
            Column("unit", "Unit", fmt="text"))
    rows: list[tuple[str, str | None, str]] = [
        ("event", _scalar(ta.get("event")), ""),
        ("t_event used (from the run's start)", _scalar(ta.get("t_event")), "s"),
        ("how it was found", _scalar(ta.get("method")), ""),
        ("given in the manifest", _scalar(bool(ta.get("from_manifest"))), ""),
    ]
    for key, label, unit in (("detected", "detected t_event", "s"),
                             ("manifest", "manifest t_event", "s"),
                             ("signal", "detection signal", ""),
                             ("threshold", "detection threshold", "")):
        if ta.get(key) is not None:
            rows.append((label, _scalar(ta.get(key)), unit))
    rows += [
        ("frame method", _scalar(fa.get("method")), ""),
        ("frame transform", _scalar(fa.get("description")), ""),
        ("rotation roll, pitch, yaw", _vec(fa.get("rpy_deg")), "deg"),
        ("rotation angle", _scalar(fa.get("angle_deg")), "deg"),
        ("rotation quaternion w, x, y, z", _vec(fa.get("quaternion"), 6), ""),
        ("translation x, y, z", _vec(fa.get("translation_m")), "m"),
        ("RMS residual after alignment", _scalar(fa.get("rms_residual_m")), "m"),
        ("alignment window", _vec(fa.get("window")), "s"),
    ]
    if fa.get("samples") is not None:
        rows.append(("alignment point pairs", _scalar(fa.get("samples")), ""))
    tilt = fa.get("tilt_used_by_simulation")
    if isinstance(tilt, Mapping):
        rows.append(("tilt assumed by the simulation", _scalar(tilt.get("method")), ""))
        rows.append(("tilt roll, pitch, yaw", _vec(tilt.get("rpy_deg")), "deg"))
    um = fa.get("umeyama")
    if isinstance(um, Mapping):
        rows.append(("trajectory fit (Umeyama), for comparison", _scalar(um.get("method")), ""))
        rows.append(("  its roll, pitch, yaw", _vec(um.get("rpy_deg")), "deg"))
        rows.append(("  its translation x, y, z", _vec(um.get("translation_m")), "m"))
        rows.append(("  its RMS residual", _scalar(um.get("rms_residual_m")), "m"))
        rows.append(("  differs from the applied one by", _scalar(um.get("difference_deg")),
                     "deg"))
        rows.append(("  and by", _scalar(um.get("difference_m")), "m"))
    ia = fa.get("initial_state_alignment")
    if isinstance(ia, Mapping):
        rows.append(("initial-state alignment differs by", _scalar(ia.get("difference_deg")),
                     "deg"))
        rows.append(("initial-state alignment offset", _scalar(ia.get("difference_m")), "m"))
    return Table("alignment", "Time and frame alignment applied", cols,
                 tuple((a, b if b is not None else "–", c) for a, b, c in rows),
                 ("The frame transform maps the model frame into the tracking frame "
                  "(tracking = R model + t); the measurement is shown after its inverse.",))


def joint_table(comparison: Mapping[str, Any], source: str) -> Table | None:
    """The joint-integrity check (distance and relative attitude between bodies)."""
    ji = _map(comparison, "joint_integrity", source)
    if not ji:
        return None
    cols = (Column("joint", "Joint", fmt="text"),
            Column("nominal", "Nominal distance", "m"),
            Column("dist_mean", "Distance mean", "m"),
            Column("dist_std", "Distance std", "m", digits=2),
            Column("dist_max", "Distance max dev", "m", digits=2),
            Column("dist_max_raw", "(raw)", "m", digits=2),
            Column("dist_drift", "Distance drift", "m", digits=2),
            Column("angle_max", "Rel. attitude max dev", "deg", digits=3),
            Column("angle_max_raw", "(raw)", "deg", digits=3),
            Column("angle_nominal", "Rel. attitude from nominal", "deg", digits=3),
            Column("angle_drift", "Rel. attitude drift", "deg", digits=3),
            Column("limits", "Limits", fmt="text"),
            Column("ok", "Held", fmt="bool"))
    rows = []
    for name, j in ji.items():
        if not isinstance(j, Mapping):
            raise ReportError(source, f"joint_integrity.{name} must be an object")
        d = _map(j, "distance_m", source)
        a = _map(j, "relative_angle_deg", source)
        th = j.get("thresholds") if isinstance(j.get("thresholds"), Mapping) else {}
        limits = ""
        if th:
            dm, ad = _opt(th, "distance_m"), _opt(th, "angle_deg")
            limits = (f"{format_number(dm * 1000) if dm is not None else '–'} mm, "
                      f"{format_number(ad) if ad is not None else '–'} deg")
        label = f"{j['joint']} ({name})" if isinstance(j.get("joint"), str) else name
        rows.append((label, _opt(d, "nominal"), _opt(d, "mean"), _opt(d, "std"),
                     _opt(d, "max_dev"), _opt(d, "max_dev_raw"), _opt(d, "drift"),
                     _opt(a, "max_dev"), _opt(a, "max_dev_raw"), _opt(a, "from_nominal"),
                     _opt(a, "drift"), limits, bool(j.get("ok", False))))
    return Table("joints", "Joint integrity (measured)", cols, tuple(rows),
                 ("Distance between the module CGs and their relative attitude over the "
                  "compared window; max dev on a 0.25 s moving mean (raw: sample by sample); a "
                  "joint that slipped or broke shows large deviations or a drift, and "
                  "Held = NO.",))


_DECAY_ORDER = ("period_s", "period_zero_crossings_s", "log_decrement", "log_decrement_peaks",
                "equilibrium_rad", "fit_rms_rad")


def _unit_of(quantity: str) -> str:
    for suffix, unit in (("_rad", "rad"), ("_s", "s"), ("_deg", "deg"), ("_m", "m")):
        if quantity.endswith(suffix):
            return unit
    return ""


def free_decay_table(comparison: Mapping[str, Any], source: str) -> Table | None:
    """Period, logarithmic decrement and equilibrium, measured beside simulated."""
    fd = _map(comparison, "free_decay", source)
    if not fd:
        return None
    cols = (Column("channel", "Channel", fmt="text"), Column("quantity", "Quantity", fmt="text"),
            Column("unit", "Unit", fmt="text"), Column("measured", "Measured"),
            Column("simulated", "Simulated"), Column("difference", "Sim − meas"))
    rank = {q: i for i, q in enumerate(_DECAY_ORDER)}
    rows = []
    methods = []
    for ch, q in fd.items():
        if not isinstance(q, Mapping):
            continue
        if isinstance(q.get("method"), str):
            methods.append(q["method"])
        for qname, vals in sorted(q.items(), key=lambda kv: (rank.get(kv[0], 99), kv[0])):
            if not isinstance(vals, Mapping):
                continue
            m, s = _opt(vals, "measured"), _opt(vals, "simulated")
            unit = _unit_of(qname)
            rows.append((ch, qname, unit, m, s,
                         (s - m) if (m is not None and s is not None) else None))
            if unit == "rad" and qname.startswith("equilibrium"):
                rows.append((ch, qname.replace("_rad", "_deg"), "deg",
                             math.degrees(m) if m is not None else None,
                             math.degrees(s) if s is not None else None,
                             math.degrees(s - m) if (m is not None and s is not None) else None))
    notes = tuple(f"Method: {m}" for m in dict.fromkeys(methods))
    return Table("free_decay", "Free decay: measured and simulated", cols, tuple(rows), notes)
