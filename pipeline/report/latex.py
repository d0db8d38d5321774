"""Booktabs LaTeX tables from :class:`~pipeline.report.tables.Table`.

The output needs ``\\usepackage{booktabs}`` (and ``siunitx`` for the micro sign in the
thrust-fit headers); numbers are set in math mode as ``3.123\\times10^{-2}``.
"""

from __future__ import annotations

import math
import re
from typing import Any

from pipeline.report.table import number_parts
from pipeline.report.tables import Column, Table, latex_symbol

_SPECIAL = {
    "\\": r"\textbackslash{}", "&": r"\&", "%": r"\%", "$": r"\$", "#": r"\#", "_": r"\_",
    "{": r"\{", "}": r"\}", "~": r"\textasciitilde{}", "^": r"\textasciicircum{}",
    "<": r"\textless{}", ">": r"\textgreater{}", "−": "-", "²": r"\textsuperscript{2}",
    "×": r"$\times$", "µ": r"\textmu{}", "–": "--", "·": r"$\cdot$", "̇": "",
}
_SPECIAL_RE = re.compile("|".join(re.escape(k) for k in _SPECIAL))


def escape(text: str) -> str:
    """Text with LaTeX's special characters escaped (run names are free text)."""
    return _SPECIAL_RE.sub(lambda m: _SPECIAL[m.group(0)], text)


def number(v: float | None, fmt: str = "sig", digits: int = 4) -> str:
    """A number in math mode: ``$0.0042$``, ``$3.123\\times10^{-2}$``; ``--`` if missing."""
    if v is None or not math.isfinite(v):
        return "--"
    mant, exp = number_parts(v, fmt, digits)
    return f"${mant}$" if exp is None else f"${mant}\\times10^{{{exp}}}$"


def cell(v: Any, column: Column) -> str:
    """One cell's LaTeX."""
    if v is None:
        return "--"
    if column.fmt == "text" or isinstance(v, str):
        if column.key == "symbol":
            sym = latex_symbol(str(v))
            if sym is not None:
                return sym
        return escape(str(v))
    if column.fmt == "bool":
        return "yes" if v else "\\textbf{no}"
    if column.fmt == "interval":
        lo, hi = v
        return f"[{number(lo, 'sig', column.digits)}, {number(hi, 'sig', column.digits)}]"
    return number(float(v), column.fmt, column.digits)


def header(column: Column) -> str:
    """A column header: its LaTeX form when given, else the escaped label and unit."""
    if column.latex is not None:
        return column.latex
    return escape(column.header)


def booktabs(table: Table, label: str | None = None, wide: bool = False,
             columns: tuple[str, ...] | None = None, caption: str | None = None) -> str:
    """A complete ``table`` (or ``table*`` when ``wide``) environment with booktabs rules.

    Args:
        table: the table.
        label: ``\\label`` key (default ``tab:<id>``).
        wide: span both columns of a two-column paper.
        columns: keys of the columns to include, in order (default: all).
        caption: caption text (default: the table's title), escaped.
    """
    keys = columns or tuple(c.key for c in table.columns)
    idx = [[c.key for c in table.columns].index(k) for k in keys]
    cols = [table.columns[i] for i in idx]
    align = "".join("l" if c.fmt in ("text", "bool") else "r" for c in cols)
    env = "table*" if wide else "table"
    lines = [
        f"\\begin{{{env}}}[tbp]",
        "\\centering",
        f"\\caption{{{escape(caption or table.title)}}}",
        f"\\label{{{label or 'tab:' + table.id}}}",
        "\\small",
        f"\\begin{{tabular}}{{@{{}}{align}@{{}}}}",
        "\\toprule",
        " & ".join(header(c) for c in cols) + r" \\",
        "\\midrule",
    ]
    for r, row in enumerate(table.rows):
        if r in table.emphasis and (r - 1) not in table.emphasis:
            lines.append("\\midrule")
        lines.append(" & ".join(cell(row[i], table.columns[i]) for i in idx) + r" \\")
    lines += ["\\bottomrule", "\\end{tabular}"]
    for note in table.notes:
        lines.append(f"\\par\\smallskip\\footnotesize {escape(note)}")
    lines += [f"\\end{{{env}}}", ""]
    return "\n".join(lines)
