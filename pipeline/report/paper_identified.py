"""The paper's table of identified parameters (``table_identified.tex``), laid out for one
3.5 in column: parameters as rows grouped by vehicle and by run, short symbols explained in
the notes, the estimate with its standard deviation in siunitx's compact form
(``0.0512(8)``), and the page's caveats as marks with a note each:

- ``h``: held (not fitted) and why;
- ``c``: a fitted interval conditional on the held parameters' values (their uncertainty
  not propagated), unless the document says otherwise (``conditional: false``);
- ``n``: the model is not adequate for a run it comes from (a run's ``adequate: false`` in the
  document's ``adequacy`` or ``runs`` block; a vehicle parameter takes every training run's);
- ``b``: at a bound; ``p``: far from its prior
  (:data:`pipeline.identify.document.PRIOR_CONFLICT_SD`).

The 95 % interval is the estimate +- 1.96 sd, said in a note; one that is not (a profile or
Student-t interval) is written as its limits' distances from the estimate, ``x^{+a}_{-b}``,
in place of the sd. A table that would not fit the column is set as
``table*`` (7.16 in). Checked against a two-column document by
tests/report/test_paper_identified.py.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from pipeline.report import latex
from pipeline.report.latex import COLUMN_WIDTH_PT, escape, unit_tex

Z95 = 1.959964
#: The first part of a module path that is not a thruster's name.
MODULE_GROUPS = ("linear_damping", "quadratic_damping", "inertia", "added_mass", "mass",
                 "weight", "buoyancy", "r_g", "r_b", "thrusters")
_AXES = {"xx": 0, "yy": 1, "zz": 2}

#: Nuisance and thruster keys -> (LaTeX symbol, what it is, for the notes).
SYMBOLS = {
    "alignment.time_shift_s": (r"$\Delta t$", "event-time shift"),
    "alignment.tilt_x_deg": (r"$\theta_x$", "frame tilt about $x$"),
    "alignment.tilt_y_deg": (r"$\theta_y$", "frame tilt about $y$"),
    "alignment.yaw_deg": (r"$\psi_\mathrm{f}$", "frame yaw"),
    "alignment.shift_x_m": (r"$\Delta x$", "frame shift along $x$"),
    "alignment.shift_y_m": (r"$\Delta y$", "frame shift along $y$"),
    "alignment.shift_z_m": (r"$\Delta z$", "frame shift along $z$"),
    "initial.roll_deg": (r"$\phi_0$", "initial roll"),
    "initial.pitch_deg": (r"$\theta_0$", "initial pitch"),
    "yaw_deg": (r"$\psi_\mathrm{T}$", "thruster yaw misalignment"),
    "pitch_deg": (r"$\theta_\mathrm{T}$", "thruster pitch misalignment"),
    "thrust_scale": (r"$s_\mathrm{T}$", "thrust scale"),
    "K_L": (r"$K_L$", ""), "K_Q": (r"$K_Q$", ""),
}

MARKS = {
    "h": "held at its prior (else vehicle-file) value, not fitted",
    "c": "interval conditional on the held parameters' values (their uncertainty is not "
         "in it)",
    "n": "the model is not adequate for a run this parameter is fitted to (its residuals "
         "exceed the noise); the interval does not cover that misfit",
    "b": "at a bound: the interval is not a reliable summary",
    "p": "far from its prior: may absorb an effect the model lacks",
}


def symbol(path: str) -> tuple[str, str]:
    """A module path's LaTeX symbol and, for the nuisance and thruster symbols, what it is."""
    head, _, rest = path.partition(".")
    if head == "linear_damping" and len(rest) == 3:
        return f"${rest[0]}_{{{rest[2]}}}$", ""
    if head == "quadratic_damping" and len(rest) == 4:
        return f"${rest[0]}_{{|{rest[2]}|{rest[3]}}}$", ""
    if head == "inertia" and rest in _AXES:
        return f"$I_{{{rest}}}$", ""
    if path in SYMBOLS:
        return SYMBOLS[path]
    if head == "thrusters":
        thruster, _, key = rest.partition(".")
        sym, what = SYMBOLS.get(key, (escape(key), ""))
        return f"{escape(thruster)} {sym}", what
    return escape(path), ""


@dataclass(frozen=True)
class Row:
    """One parameter as set: its group (vehicle or run), symbol, unit and cells, marks."""

    group: str
    name: str
    symbol: str
    unit: str
    nominal: str
    estimate: str
    marks: tuple[str, ...]
    held_reason: str = ""


def _num(v: float | None, digits: int = 3) -> str:
    """``v`` as a siunitx ``\\num`` (an exponent when it is tiny or large)."""
    if v is None or not math.isfinite(v):
        return "--"
    if v == 0:
        return r"\num{0}"
    e = math.floor(math.log10(abs(v)))
    if -3 <= e < 4:
        return rf"\num{{{float(f'{v:.{digits}g}'):g}}}"
    return rf"\num{{{v / 10 ** e:.{digits - 1}f}e{e}}}"


def _with_sd(v: float, sd: float | None) -> str:
    """``\\num{0.0512(8)}``: the estimate to the sd's second significant digit."""
    if sd is None or not sd > 0:
        return _num(v, 4)
    e = math.floor(math.log10(max(abs(v), sd)))
    scale = e if not -3 <= e < 4 else 0
    text = latex._with_error(v / 10 ** scale, sd / 10 ** scale)
    return rf"\num{{{text}{f'e{scale}' if scale else ''}}}"


def run_verdicts(doc: Mapping[str, Any]) -> dict[str, bool]:
    """run -> adequate, from the document's ``adequacy`` or ``runs`` block when it has one
    (a mapping run -> {"adequate": bool}, or {"runs": that}); empty otherwise."""
    out: dict[str, bool] = {}
    for key in ("adequacy", "runs"):
        block = doc.get(key)
        if isinstance(block, Mapping) and isinstance(block.get("runs"), Mapping):
            block = block["runs"]
        if not isinstance(block, Mapping):
            continue
        for run, entry in block.items():
            if isinstance(entry, Mapping) and isinstance(entry.get("adequate"), bool):
                out.setdefault(str(run), entry["adequate"])
    return out


def _symmetric(p: Mapping[str, Any]) -> bool:
    ci, sd = p.get("ci95"), p.get("sd")
    if not ci or sd is None:
        return True
    est = float(p["estimate"])
    return all(math.isclose(a, b, rel_tol=1e-6, abs_tol=1e-12 + 1e-6 * sd) for a, b in
               ((ci[0], est - Z95 * sd), (ci[1], est + Z95 * sd)))


def rows_of(doc: Mapping[str, Any]) -> list[Row]:
    """The table's rows in the document's order, grouped by vehicle and run."""
    verdicts = run_verdicts(doc)
    training = list(doc.get("training_runs", ()))
    bad_training = [r for r in training if verdicts.get(r) is False]
    any_held = any(not str(p.get("status", "")).startswith("fitted") for p in doc["parameters"])
    rows = []
    for p in doc["parameters"]:
        name = p["name"]
        if name.startswith("runs."):
            run = next((r for r in sorted([*training, *doc.get("validation_runs", ())],
                                          key=len, reverse=True)
                        if name.startswith(f"runs.{r}.")), name.split(".")[1])
            rest = name[len(f"runs.{run}."):]
            head, _, tail = rest.partition(".")
            group = f"Run {run}"
            if head in ("alignment", "initial"):
                sym = symbol(rest)[0]
            elif tail.partition(".")[0] in MODULE_GROUPS:
                sym = f"{escape(head)} {symbol(tail)[0]}"
            else:  # a thruster of the module: MODULE.THRUSTER.KEY
                sym = f"{escape(head)} {symbol('thrusters.' + tail)[0]}"
            inadequate = verdicts.get(run) is False
        else:
            vehicle, _, path = name.partition(".")
            group = f"Vehicle {vehicle}"
            sym = symbol(path)[0]
            inadequate = bool(bad_training)
        if p.get("adequate") is False:
            inadequate = True
        fitted = str(p.get("status", "")).startswith("fitted")
        marks = []
        if not fitted:
            marks.append("h")
        else:
            if p.get("conditional", any_held):
                marks.append("c")
            if inadequate:
                marks.append("n")
            note = str(p.get("note", ""))
            if "at a bound" in note:
                marks.append("b")
            if "prior sd from its prior" in note:
                marks.append("p")
        est, ci = float(p["estimate"]), p.get("ci95")
        if not fitted:
            estimate = _num(est, 4)
        elif ci and not _symmetric(p):
            estimate = (f"{_num(est, 3)}$^{{+{_num(ci[1] - est, 2)}}}"
                        f"_{{-{_num(est - ci[0], 2)}}}$")
        else:
            estimate = _with_sd(est, p.get("sd"))
        rows.append(Row(group, name, sym, unit_tex(p["unit"]) if p.get("unit") else "",
                        _num(p.get("nominal")), estimate, tuple(marks),
                        "" if fitted else str(p["status"]).removeprefix("held: ")))
    # vehicles first, then runs, each group together in the order it first appears
    order = list(dict.fromkeys(r.group for r in rows))
    rank = {g: (not g.startswith("Vehicle "), i) for i, g in enumerate(order)}
    return sorted(rows, key=lambda r: rank[r.group])


_MOVES = re.compile(r"moves with (\S+) at r = ([-+0-9.]+) \(\|r\| > [0-9.]+\)")


def held_reason(reason: str, rows: Sequence[Row], group: str) -> str:
    """A held parameter's reason in LaTeX, the parameter it moves with by its symbol."""
    def sub(m: re.Match) -> str:
        other = next((r for r in rows if r.name == m.group(1)), None)
        if other is None:
            return escape(m.group(0))
        where = "" if other.group == group else f" ({escape(other.group)})"
        return f"moves with {other.symbol}{where} at $r = {m.group(2)}$"

    out, last = [], 0
    for m in _MOVES.finditer(reason):
        out += [escape(reason[last:m.start()]), sub(m)]
        last = m.end()
    return "".join([*out, escape(reason[last:])])


def _mark(marks: Sequence[str]) -> str:
    return rf"\textsuperscript{{{','.join(marks)}}}" if marks else ""


def identified(doc: Mapping[str, Any], label: str = "tab:identified") -> str:
    """The ``table`` (or ``table*``) of the identified parameters (module docstring)."""
    rows = rows_of(doc)
    asymmetric = any(not _symmetric(p) for p in doc["parameters"])
    fitted = [r for r in rows if "h" not in r.marks]
    all_c = bool(fitted) and all("c" in r.marks for r in fitted)
    if all_c:  # one mark on the header says it of every fitted row
        rows = [Row(r.group, r.name, r.symbol, r.unit, r.nominal, r.estimate,
                    tuple(m for m in r.marks if m != "c"), r.held_reason) for r in rows]
    head_mark = _mark(["c"]) if all_c else ""
    cols, n = "@{}llrr@{}", 4
    header = ["Parameter", "Unit", "Nominal", f"Identified{head_mark}"]
    body, group = [], None
    for r in rows:
        if r.group != group:
            if group is not None:
                body.append(r"\addlinespace[2pt]")
            body.append(rf"\multicolumn{{{n}}}{{@{{}}l}}{{\emph{{{escape(r.group)}}}}} \\")
            group = r.group
        cells = [r.symbol + _mark(r.marks), r.unit, r.nominal, r.estimate]
        body.append(" & ".join(cells) + r" \\")
    notes = _notes(doc, rows, asymmetric, all_c)
    width = _estimate_pt(rows)
    env = "table" if width <= 0.985 * COLUMN_WIDTH_PT else "table*"
    lines = [f"\\begin{{{env}}}[tbp]", "\\centering",
             "\\caption{Identified parameters}", f"\\label{{{label}}}", latex.FONT,
             "\\setlength{\\tabcolsep}{3pt}",
             "\\sisetup{uncertainty-mode=compact}",
             f"\\begin{{tabular}}{{{cols}}}", "\\toprule", " & ".join(header) + r" \\",
             "\\midrule", *body, "\\bottomrule", "\\end{tabular}",
             "\\par\\smallskip\\parbox{\\linewidth}{\\raggedright\\scriptsize "
             + " ".join(notes) + "}", f"\\end{{{env}}}", ""]
    return "\n".join(lines)


def _notes(doc: Mapping[str, Any], rows: Sequence[Row], asymmetric: bool,
           all_c: bool) -> list[str]:
    """The notes under the table: the numbers, the symbols, then one per mark used."""
    out = ["Nominal: the vehicle file's value; identified: estimate with its standard "
           "deviation in the last digits, e.g. 0.0512(8) = $0.0512 \\pm 0.0008$."]
    out.append("95\\,\\% interval: estimate $\\pm 1.96$ sd" + (
        "; $x^{+a}_{-b}$: the interval $[x - b, x + a]$ where it is not that." if asymmetric
        else "."))
    symbols = {}
    for p in doc["parameters"]:
        last = p["name"].split(".")
        for key in (".".join(last[-2:]), last[-1]):
            if key in SYMBOLS and SYMBOLS[key][1]:
                symbols[SYMBOLS[key][0]] = SYMBOLS[key][1]
                break
    if symbols:
        out.append("; ".join(f"{k}: {v}" for k, v in symbols.items()) + ".")
    used = dict.fromkeys(m for r in rows for m in r.marks)
    if all_c:
        used = {"c": None, **used}
    for m in ("h", "c", "n", "b", "p"):
        if m not in used:
            continue
        text = MARKS[m]
        if m == "c" and all_c:
            text = "every fitted " + text.replace("interval conditional", "interval is "
                                                   "conditional")
        if m == "h":
            reasons = "; ".join(f"{r.symbol} ({escape(r.group)}): "
                                f"{held_reason(r.held_reason, rows, r.group)}"
                                for r in rows if "h" in r.marks)
            text = f"{text}: {reasons}"
        if m == "n":
            bad = [r for r, ok in run_verdicts(doc).items() if not ok]
            text = f"{text} ({escape(', '.join(bad))})" if bad else text
        out.append(f"\\textsuperscript{{{m}}}\\,{text}.")
    return out


def _estimate_pt(rows: Sequence[Row]) -> float:
    """A rough width of the tabular in \\footnotesize, pt (for table against table*)."""
    def w(cells: Sequence[str]) -> int:
        return max((len(latex._visible(c)) for c in cells), default=1)

    cols = [[r.symbol + ",".join(r.marks) for r in rows], [r.unit for r in rows],
            [r.nominal for r in rows], [r.estimate for r in rows]]
    return sum(w(c) * latex._CHAR_PT for c in cols) + 6.0 * (len(cols) - 1)
