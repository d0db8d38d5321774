"""The paper's LaTeX tables: which columns each export keeps, their headers, units, digits
and whether it fills one column (3.5 in) or both (``table*``, 7.16 in).

Built from the campaign tables (:func:`pipeline.report.campaign_page.campaign_tables`) that the HTML
pages show; only the LaTeX layout differs (the HTML tables are not changed here). The column
exports are checked against a two-column document by tests/report/test_latex_compile.py.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from pipeline.report import latex
from pipeline.report.latex import TexColumn, best_scale, escape, unit_tex
from pipeline.report.tables import Column, Table, latex_symbol

#: Thrust models by name (pipeline.thrust) -> the paper's equation.
MODEL_EQUATIONS = {"K_L n + K_Q |n| n": "(34)", "K |n| n": "(33)"}


@dataclasses.dataclass(frozen=True)
class TexExport:
    """One LaTeX table of the paper exports: file name, text, what it is."""

    name: str
    text: str
    description: str


def _numbers(table: Table, keys: Sequence[str]) -> list[float]:
    idx = [[c.key for c in table.columns].index(k) for k in keys]
    return [float(r[i]) for r in table.rows for i in idx
            if isinstance(r[i], (int, float)) and not isinstance(r[i], bool)]


def mse_wide(wide: Table, unit: str) -> str:
    """Table II's layout (runs as columns), the MSE in one power of ten given in the caption."""
    numeric = [c.key for c in wide.columns if c.numeric]
    values = _numbers(wide, numeric)
    scale = best_scale(values, 3)
    # this campaign to two significant digits, the paper's values as it gives them
    ours = tuple(None if v is None else float(f"{v:.2g}") for v in wide.rows[0][1:])
    rows = (("This work", *ours), ("Paper", *wide.rows[1][1:]))
    table = dataclasses.replace(wide, rows=rows)
    cols = [TexColumn("what", header="")] + [
        TexColumn(k, unit="", scale=scale, digits=3, scale_in_unit=False) for k in numeric]
    power = f"$10^{{{scale}}}$\\," if scale else ""
    caption = ("Mean square error between simulation and data "
               f"({power}{unit_tex(unit)})")
    notes = [escape(wide.notes[0]), r"$\mu$, $\sigma$: mean and spread (std, $n-1$); the "
             "paper's over its five runs."]
    return latex.booktabs(table, "tab:mse", None, cols, caption_tex=caption, notes=notes)


def _runs_without_kind(table: Table) -> Table:
    """The MSE table with the kind folded into the summary rows (``mean (n = 5)``)."""
    keys = [c.key for c in table.columns]
    run, kind = keys.index("run"), keys.index("kind")
    rows = []
    for i, r in enumerate(table.rows):
        if i in table.emphasis and r[kind]:
            r = (*r[:run], f"{r[run]} ({r[kind]})", *r[run + 1:])
        rows.append(r)
    return dataclasses.replace(table, rows=tuple(rows))


def mse_runs(table: Table, label: str, hydrodynamic: bool = False) -> str:
    """The MSE per run with the position and angle MSE (and the paper's values)."""
    keys = [c.key for c in table.columns]
    t = _runs_without_kind(table)
    # the columns of one unit share one power of ten
    by_unit: dict[str, list[str]] = {}
    for c in table.columns:
        if c.key in ("mse", "position_mse", "angle_mse", "paper"):
            by_unit.setdefault(c.unit, []).append(c.key)
    scale = {k: best_scale(_numbers(table, ks), 3) for ks in by_unit.values() for k in ks}
    cols = [TexColumn("run", header="Run"), TexColumn("mse", digits=3, scale=scale["mse"]),
            TexColumn("position_mse", digits=3, scale=scale["position_mse"]),
            TexColumn("angle_mse", digits=3, scale=scale["angle_mse"])]
    notes = [escape(n) for n in table.notes]
    same = all(r[keys.index("mse")] == r[keys.index("position_mse")] for r in table.rows)
    if hydrodynamic and same:  # the thrust steps' metric is the position MSE
        cols.pop(1)
        notes.insert(0, r"MSE of the position channels ($e_p$, the runs' metric) and of the "
                     r"Euler angles ($e_\Theta$).")
        notes = [n for n in notes if not n.startswith("MSE: the metric")]
    if "paper" in keys:
        cols.append(TexColumn("paper", digits=3, scale=scale["paper"]))
    return latex.booktabs(t, label, None, cols, notes=notes)


def _thrust_labels(table: Table) -> tuple[Table, list[str]]:
    """Thrust rows labelled by vehicle, or by run when it names none (numbered when a
    vehicle has several fits, ``, reverse`` for the fit to n < 0), the paper's row as
    ``Paper``; and notes on the labels."""
    if table.columns[0].key != "vehicle":  # no fit names a vehicle: the label column first
        table = dataclasses.replace(
            table, columns=(Column("vehicle", "Vehicle", fmt="text"), *table.columns),
            rows=tuple(("", *r) for r in table.rows))
    keys = [c.key for c in table.columns]
    veh, run = keys.index("vehicle"), keys.index("run")
    forward = [r for i, r in enumerate(table.rows)
               if i not in table.emphasis and "(reverse" not in str(r[run])]
    count: dict[str, int] = {}

    def fit_label(r: tuple[Any, ...]) -> str:  # the vehicle, or the run when it names none
        return str(r[veh]) if r[veh] else str(r[run])

    for r in forward:
        count[fit_label(r)] = count.get(fit_label(r), 0) + 1
    seen: dict[str, int] = {}
    labels: dict[str, str] = {}
    rows, named = [], []
    for i, r in enumerate(table.rows):
        name = str(r[run])
        if i in table.emphasis:
            label = "Paper"
        elif "(reverse" in name:
            label = labels.get(name.split(" (reverse")[0], fit_label(r)) + ", reverse"
        else:
            v = fit_label(r)
            seen[v] = seen.get(v, 0) + 1
            label = f"{v} {seen[v]}" if count[v] > 1 else v
            labels[name] = label
            if label != name:
                named.append(f"{label} = {name}")
        rows.append((*r[:veh], label, *r[veh + 1:]))
    notes = [f"Runs: {'; '.join(named)}." if named else "",
             "Reverse: the fit to n < 0." if any("(reverse" in str(r[run])
                                               for r in table.rows) else "",
             "Paper: its Table IV." if table.emphasis else ""]
    return dataclasses.replace(table, rows=tuple(rows)), [escape(n) for n in notes if n]


def thrust_column(table: Table) -> str:
    """Table IV's layout for one column: K_L and K_Q with their standard errors, R², RMSE."""
    t, notes = _thrust_labels(table)
    cols = [TexColumn("vehicle", header="Fit"),
            TexColumn("K_L", header="$K_L$", uncertainty="K_L_se"),
            TexColumn("K_Q", header="$K_Q$", uncertainty="K_Q_se"),
            TexColumn("R2", header="$R^2$", unit=""), TexColumn("rmse", header="RMSE", digits=2)]
    notes = [r"Fit of $f = K_L n + K_Q |n| n$, $n$ = PWM $-$ neutral (eq.~34); standard errors "
             r"in parentheses, in units of the last digit.", *notes]
    return latex.booktabs(t, "tab:thrust", None, cols,
                          caption="Least-squares fit of the thrust data to eq. (34)",
                          notes=notes)


def thrust_full(table: Table) -> str:
    """Every thrust fit with 95 % intervals, points and the model preferred, both columns
    (no run column when no fit names a vehicle: the fits are labelled by run already)."""
    per_run = table.columns[0].key != "vehicle"
    t, notes = _thrust_labels(table)
    keys = [c.key for c in t.columns]
    run, pref = keys.index("run"), keys.index("preferred")
    rows = tuple((*r[:run], "" if "(reverse" in str(r[run]) else r[run], *r[run + 1:pref],
                  MODEL_EQUATIONS.get(str(r[pref]), r[pref]) if r[pref] else None,
                  *r[pref + 1:]) for r in t.rows)
    t = dataclasses.replace(t, rows=rows)
    cols = [TexColumn("vehicle", header="Fit"),
            *([] if per_run else [TexColumn("run", header="Run")]),
            TexColumn("K_L", header="$K_L$", uncertainty="K_L_se"),
            TexColumn("K_L_ci95", header=r"95\,\% CI"),
            TexColumn("K_Q", header="$K_Q$", uncertainty="K_Q_se"),
            TexColumn("K_Q_ci95", header=r"95\,\% CI"),
            TexColumn("R2", header="$R^2$", unit=""), TexColumn("rmse", header="RMSE", digits=2),
            TexColumn("plateaus", header="$n$", unit=""), TexColumn("preferred", header="Model")]
    notes = [r"$f = K_L n + K_Q |n| n$, $n$ = PWM $-$ neutral; standard errors in parentheses "
             r"(units of the last digit); CI: 95\,\% interval; $n$: plateaus fitted; Model: the "
             r"one preferred by AIC, (34) $K_L n + K_Q|n|n$ or (33) $K|n|n$.", *notes]
    return latex.booktabs(t, "tab:thrust-full", True, cols,
                          caption=table.title, notes=notes)


def joint_loads(table: Table) -> str:
    """The design loads (peak |F|, |M| per scenario and joint) in one column; the runs and
    times that set them are in the CSV."""
    keys = [c.key for c in table.columns]
    sc = keys.index("scenario")
    rows = tuple((*r[:sc], Path(str(r[sc])).stem, *r[sc + 1:]) for r in table.rows)
    t = dataclasses.replace(table, rows=rows)
    cols = [TexColumn("scenario", header="Scenario"), TexColumn("joint", header="Joint"),
            TexColumn("peak_F", header=r"$\max|F|$", digits=3),
            TexColumn("peak_M", header=r"$\max|M|$", digits=3)]
    notes = ["Largest force and moment magnitudes over the simulated runs of each scenario: "
             "the wrench the joint exerts on module A at the joint point, in A's body frame."]
    return latex.booktabs(t, "tab:joint-loads", None, cols, notes=[escape(n) for n in notes])


_THRUSTER_ROW = re.compile(r"^(?P<thruster>.+): (?P<sym>K_L|K_Q)$")


def _symbol_tex(symbol: str) -> str:
    sym = latex_symbol(symbol)
    if sym is not None:
        return sym
    m = _THRUSTER_ROW.match(symbol)
    if m:
        return f"${m['sym']}$ ({escape(m['thruster'])})"
    return escape(symbol)


def parameters(table: Table) -> str:
    """A parameter table (Tables I, III): symbols and units in LaTeX, one column per set;
    a set named ``A (standard.toml)`` has its file in the unit row."""
    keys = [c.key for c in table.columns]
    sym, unit = keys.index("symbol"), keys.index("unit")
    rows = tuple((*r[:sym], _symbol_tex(str(r[sym])), *r[sym + 1:unit],
                  unit_tex(str(r[unit])) if r[unit] else "", *r[unit + 1:])
                 for r in table.rows)
    t = dataclasses.replace(table, rows=rows)
    cols = [TexColumn("symbol", header="", raw=True), TexColumn("unit", header="Unit", raw=True)]
    for c in table.columns[2:]:
        name, _, rest = c.label.partition(" (")
        cols.append(TexColumn(c.key, header=escape(name),
                              unit=escape(f"({rest}") if rest else "", scale=None))
    return latex.booktabs(t, f"tab:{table.id}", None, cols)


def exports(tables: Mapping[str, Table | None], parameter_tables: Sequence[Table]
            ) -> list[TexExport]:
    """Every LaTeX table of the paper exports, in the order of MANIFEST.json."""
    out: list[TexExport] = []
    mse, wide = tables.get("mse"), tables.get("mse_wide")
    if mse is not None and wide is not None:
        unit = next(c.unit for c in mse.columns if c.key == "mse")
        out.append(TexExport("table_mse.tex", mse_wide(wide, unit),
                             "Table II layout: runs as columns"))
        out.append(TexExport("table_mse_runs.tex", mse_runs(mse, "tab:mse-runs"),
                             "MSE per run with position and angle MSE, mean and spread"))
    if (hydrodynamic := tables.get("mse_hydrodynamic")) is not None:
        out.append(TexExport("table_mse_hydrodynamic.tex",
                             mse_runs(hydrodynamic, "tab:mse-hydrodynamic",
                                      hydrodynamic=True), "MSE of the thrust steps, m^2"))
    if (thrust := tables.get("thrust")) is not None:
        out.append(TexExport("table_thrust.tex", thrust_column(thrust),
                             "Table IV layout per vehicle (or run)"))
        out.append(TexExport("table_thrust_full.tex", thrust_full(thrust),
                             "Thrust fits with 95 % intervals and model choice"))
    if (loads := tables.get("joint_loads")) is not None:
        out.append(TexExport("table_joint_loads.tex", joint_loads(loads),
                             "Peak joint loads per scenario (design loads), N and N m, "
                             "column width"))
    for table in parameter_tables:
        out.append(TexExport(f"table_{table.id}.tex", parameters(table), table.title))
    return out
