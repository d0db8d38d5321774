"""Report tables as data: the MSE table (paper Table II) and the per-run metrics, built from
the typed comparisons (:class:`~pipeline.compare.result.Comparison`).

The table primitives are in :mod:`pipeline.report.table`, the thrust-fit tables (Table IV)
in :mod:`pipeline.report.thrust_tables`, the module parameters (Tables I and III) in
:mod:`pipeline.report.params`; they are re-exported here, where the renderers look for them.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from pipeline.compare.paper import PAPER_TABLE_II, PAPER_TABLE_IV
from pipeline.compare.result import Comparison
from pipeline.core.errors import ReportError
from pipeline.report.params import PARAMETER_ROWS, latex_symbol, parameter_table, parameter_value
from pipeline.report.table import (
    FORMATS,
    Cell,
    Column,
    Table,
    format_number,
    format_value,
    pretty_unit,
    spread,
)
from pipeline.report.thrust_tables import (
    _num,
    alternatives_table,
    hysteresis_table,
    plateau_table,
    thrust_fit_table,
)

__all__ = [
    "FORMATS", "PAPER_TABLE_II", "PAPER_TABLE_IV", "PARAMETER_ROWS", "Cell", "Column",
    "MseEntry", "Table", "alignment_table", "alternatives_table", "channel_table",
    "format_number", "format_value", "free_decay_table", "hysteresis_table", "joint_table",
    "latex_symbol", "mse_entries", "mse_table", "mse_table_wide", "parameter_table",
    "parameter_value", "plateau_table", "pretty_unit", "run_metrics_table", "spread",
    "thrust_fit_table", "warnings_of",
]


# --- the MSE table (Table II) -----------------------------------------------------------


def _map(doc: Mapping[str, Any], key: str, where: str, required: bool = False) -> Mapping[str, Any]:
    """An object of summary.json; a ReportError naming the file and key otherwise."""
    v = doc.get(key)
    if v is None:
        if required:
            raise ReportError(where, f"missing table {key!r}; re-run the stage that writes it")
        return {}
    if not isinstance(v, Mapping):
        raise ReportError(where, f"{key!r} must be a JSON object, got {type(v).__name__}")
    return v


@dataclass(frozen=True)
class MseEntry:
    """One run's MSE figures (from its comparison).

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


def mse_entries(comparisons: Mapping[str, Comparison]) -> list[MseEntry]:
    """Per-run MSE figures (run name -> comparison)."""
    return [MseEntry(name, c.kind, c.mse.primary, c.mse.position_m2, c.mse.angle_rad2)
            for name, c in comparisons.items()]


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
    values_paper = list(PAPER_TABLE_II) if paper else []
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


# --- per-run metrics ---------------------------------------------------------------------

_AXIS_RANK = {c: i for i, c in enumerate(("x", "y", "z", "roll", "pitch", "yaw"))}


def _channel_order(name: str) -> tuple[str, int, str]:
    body, _, ch = name.rpartition(".")
    return (body, _AXIS_RANK.get(ch, len(_AXIS_RANK)), ch)


def channel_table(comparison: Comparison) -> Table:
    """MSE and RMSE per channel (body.x ... body.yaw), with the angle RMSE in degrees too."""
    cols = (Column("channel", "Channel", fmt="text"), Column("unit", "Unit", fmt="text"),
            Column("mse", "MSE"), Column("rmse", "RMSE"),
            Column("rmse_deg", "RMSE", "deg", digits=3))
    rows = []
    for name in sorted(comparison.channels, key=_channel_order):
        ch = comparison.channels[name]
        deg = math.degrees(ch.rmse) if ch.unit == "rad" else None
        rows.append((name, f"{ch.unit}²" if ch.unit else "", ch.mse, ch.rmse, deg))
    return Table("channels", "Error per channel over the compared window", cols, tuple(rows),
                 ("MSE is in the channel's unit squared; RMSE in its unit.",))


def run_metrics_table(comparison: Comparison) -> Table:
    """The run's headline numbers: primary MSE (and what it is), position and angle MSE,
    the compared window."""
    mse, window = comparison.mse, comparison.window
    cols = (Column("metric", "Metric", fmt="text"), Column("value", "Value"),
            Column("unit", "Unit", fmt="text"), Column("what", "Definition", fmt="text"))
    channels = ", ".join(mse.primary_channels)
    rows: list[tuple[Any, ...]] = [
        ("primary MSE", mse.primary, pretty_unit(mse.primary_unit),
         mse.primary_definition or channels),
        ("position MSE", mse.position_m2, "m²", "mean of the position-channel MSEs"),
        ("angle MSE", mse.angle_rad2, "rad²", "mean of the Euler-angle-channel MSEs"),
    ]
    if channels:
        rows.append(("primary channels", None, "", channels))
    rows += [("window start", window.start_s, "s", f"after the {window.reference}"),
             ("window end", window.end_s, "s", f"after the {window.reference}"),
             ("samples compared", window.samples, "", window.time_base)]
    return Table("metrics", "Run metrics", cols, tuple(rows))


def warnings_of(comparison: Comparison) -> list[str]:
    """The comparison's warnings (and its time alignment's), de-duplicated, in order."""
    return list(dict.fromkeys([*comparison.warnings, *comparison.time_alignment.warnings]))


def _vec(v: Sequence[float], digits: int = 4) -> str:
    return ", ".join(format_number(float(x), "sig", digits) for x in v)


def _scalar(v: Any) -> str | None:
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, (int, float)):
        return format_number(float(v))
    if isinstance(v, str):
        return v
    return None


def alignment_table(comparison: Comparison) -> Table:
    """The release/onset (time) and tracking-to-model (frame) alignment that were applied."""
    ta, fa = comparison.time_alignment, comparison.frame_alignment
    ap, tr = fa.applied, fa.applied.transform
    cols = (Column("item", "Alignment", fmt="text"), Column("value", "Value", fmt="text"),
            Column("unit", "Unit", fmt="text"))
    rows: list[tuple[str, str | None, str]] = [
        ("event", ta.event, ""),
        ("t_event used (from the run's start)", _scalar(ta.t_event), "s"),
        ("how it was found", ta.method, ""),
        ("given in the manifest", _scalar(ta.from_manifest), ""),
    ]
    for value, label, unit in ((ta.detected, "detected t_event", "s"),
                               (ta.manifest, "manifest t_event", "s"),
                               (ta.signal or None, "detection signal", ""),
                               (ta.threshold, "detection threshold", "")):
        if value is not None:
            rows.append((label, _scalar(value), unit))
    rows += [
        ("frame method", ap.method, ""),
        ("frame transform", ap.description, ""),
        ("rotation roll, pitch, yaw", _vec(tr.rpy_deg), "deg"),
        ("rotation angle", _scalar(tr.angle_deg), "deg"),
        ("rotation quaternion w, x, y, z", _vec(tr.quaternion, 6), ""),
        ("translation x, y, z", _vec(tr.translation_m), "m"),
        ("RMS residual after alignment", _scalar(ap.rms_residual_m), "m"),
        ("alignment window", _vec(ap.window), "s"),
    ]
    if ap.samples is not None:
        rows.append(("alignment point pairs", _scalar(ap.samples), ""))
    rows.append(("tilt assumed by the simulation", fa.tilt_method, ""))
    rows.append(("tilt roll, pitch, yaw", _vec(fa.tilt.rpy_deg), "deg"))
    if fa.umeyama is not None and fa.umeyama_difference is not None:
        um = fa.umeyama
        rows.append(("trajectory fit (Umeyama), for comparison", um.method, ""))
        rows.append(("  its roll, pitch, yaw", _vec(um.transform.rpy_deg), "deg"))
        rows.append(("  its translation x, y, z", _vec(um.transform.translation_m), "m"))
        rows.append(("  its RMS residual", _scalar(um.rms_residual_m), "m"))
        rows.append(("  differs from the applied one by", _scalar(fa.umeyama_difference.deg),
                     "deg"))
        rows.append(("  and by", _scalar(fa.umeyama_difference.m), "m"))
    if fa.initial_difference is not None:
        rows.append(("initial-state alignment differs by", _scalar(fa.initial_difference.deg),
                     "deg"))
        rows.append(("initial-state alignment offset", _scalar(fa.initial_difference.m), "m"))
    return Table("alignment", "Time and frame alignment applied", cols,
                 tuple((a, b if b is not None else "–", c) for a, b, c in rows),
                 ("The frame transform maps the model frame into the tracking frame "
                  "(tracking = R model + t); the measurement is shown after its inverse.",))


def joint_table(comparison: Comparison) -> Table | None:
    """The joint-integrity check (distance and relative attitude between bodies)."""
    if not comparison.joint_integrity:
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
    for name, j in comparison.joint_integrity.items():
        d, a, th = j.distance, j.relative_angle, j.thresholds
        limits = f"{format_number(th.distance_m * 1000)} mm, {format_number(th.angle_deg)} deg"
        rows.append((f"{j.joint} ({name})" if j.joint else name, d.nominal, d.mean, d.std,
                     d.max_dev, d.max_dev_raw, d.drift, a.max_dev, a.max_dev_raw,
                     a.from_nominal, a.drift, limits, j.ok))
    return Table("joints", "Joint integrity (measured)", cols, tuple(rows),
                 ("Distance between the module CGs and their relative attitude over the "
                  "compared window; max dev on a 0.25 s moving mean (raw: sample by sample); a "
                  "joint that slipped or broke shows large deviations or a drift, and "
                  "Held = NO.",))


def _unit_of(quantity: str) -> str:
    for suffix, unit in (("_rad", "rad"), ("_s", "s"), ("_deg", "deg"), ("_m", "m")):
        if quantity.endswith(suffix):
            return unit
    return ""


def _deg(v: float | None) -> float | None:
    return None if v is None else math.degrees(v)


def free_decay_table(comparison: Comparison) -> Table | None:
    """Period, logarithmic decrement and equilibrium, measured beside simulated."""
    if not comparison.free_decay:
        return None
    cols = (Column("channel", "Channel", fmt="text"), Column("quantity", "Quantity", fmt="text"),
            Column("unit", "Unit", fmt="text"), Column("measured", "Measured"),
            Column("simulated", "Simulated"), Column("difference", "Sim − meas"))
    rows = []
    methods = []
    for ch, decay in comparison.free_decay.items():
        methods.append(decay.method)
        for qname, p in decay.quantities():
            rows.append((ch, qname, _unit_of(qname), p.measured, p.simulated, p.difference))
            if qname == "equilibrium_rad":
                rows.append((ch, "equilibrium_deg", "deg", _deg(p.measured),
                             _deg(p.simulated), _deg(p.difference)))
    notes = tuple(f"Method: {m}" for m in dict.fromkeys(methods))
    return Table("free_decay", "Free decay: measured and simulated", cols, tuple(rows), notes)

