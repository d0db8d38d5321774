"""Booktabs LaTeX tables from :class:`~pipeline.report.tables.Table`, sized for a two-column
paper (3.5 in columns, 7.16 in text width: the IEEE layout the figures are drawn for).

The output needs ``\\usepackage{booktabs}`` and ``\\usepackage{siunitx}`` (v3). Numeric
columns are siunitx ``S`` columns with a ``table-format`` computed from their cells, so the
decimal markers line up; values are rounded here to the column's significant digits. A
column whose values are all small (or all large) shows them in a power of ten stated in its
unit row (``$10^{-3}$ rad$^2$``); one whose values span too many decades for that is set in
scientific notation per cell. Symbols go in a first header row and units in a second. A
table that would not fit a column is set as ``table*`` (both columns).
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

from pipeline.report.table import number_parts, pretty_unit
from pipeline.report.tables import Column, Table, latex_symbol

COLUMN_WIDTH_PT = 3.5 * 72.27
TEXT_WIDTH_PT = 7.16 * 72.27
#: Table font: IEEE sets tables in \footnotesize (8 pt); its mean glyph width, pt.
FONT = "\\footnotesize"
_CHAR_PT = 4.3
_TABCOLSEP_PT = 4.0

_SPECIAL = {
    "\\": r"\textbackslash{}", "&": r"\&", "%": r"\%", "$": r"\$", "#": r"\#", "_": r"\_",
    "{": r"\{", "}": r"\}", "~": r"\textasciitilde{}", "^": r"\textasciicircum{}",
    "<": r"\textless{}", ">": r"\textgreater{}", "−": "-", "²": r"\textsuperscript{2}",
    "³": r"\textsuperscript{3}", "†": r"\textsuperscript{\dag}",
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


def unit_tex(unit: str) -> str:
    """A unit in LaTeX: ``rad^2`` -> ``rad$^2$``, ``N/us`` -> ``N/\\si{\\micro s}``."""
    out = escape(pretty_unit(re.sub(r"\bus\b", "µs", unit)).replace("µs", "\x00"))
    out = out.replace(r"\textsuperscript{2}", "$^2$").replace(r"\textsuperscript{3}", "$^3$")
    out = re.sub(r"(?<=[A-Za-z0-9}$]) (?=[A-Za-z\\])", r"\\,", out.replace("$$", ""))
    return out.replace("\x00", r"\si{\micro s}")


@dataclass(frozen=True)
class TexColumn:
    """How one column of a :class:`Table` is set in LaTeX.

    Attributes:
        key: the table column.
        header: LaTeX of the header (default: the column's ``latex`` or escaped label).
        unit: LaTeX of the unit (default: the column's unit); shown in the unit row.
        digits: significant digits (default: the column's).
        scale: power of ten the values are shown in (``"auto"``: chosen from the values;
            None: none).
        uncertainty: key of a column of standard errors, shown in parentheses
            (``3.21(31)``: the error in units of the last digit, two digits).
        raw: the text cells are LaTeX already (not escaped).
        scale_in_unit: state the power of ten in the unit row (else the caption says it).
    """

    key: str
    header: str | None = None
    unit: str | None = None
    digits: int | None = None
    scale: int | Literal["auto"] | None = "auto"
    uncertainty: str | None = None
    raw: bool = False
    scale_in_unit: bool = True


def auto_scale(values: Sequence[float]) -> int | None:
    """The power of ten to show a column's values in, or None (plain digits).

    Plain when the largest magnitude is in [0.1, 10^4) and nothing is set in more than
    four leading zeros; else the power of the largest when every value is within three
    decades of it; else None (the cells go scientific, see :func:`needs_exponent`).
    """
    mags = [abs(v) for v in values if v is not None and math.isfinite(v) and v != 0]
    if not mags:
        return None
    big, small = max(mags), min(mags)
    if 0.1 <= big < 1e4 and small >= 1e-5:
        return None
    if small >= big * 1e-3:
        return math.floor(math.log10(big) + 1e-12)
    return None


def best_scale(values: Sequence[float], digits: int = 3) -> int | None:
    """The power of ten, a multiple of three (as the SI prefixes), that sets ``values`` (one
    quantity over several columns) in the fewest characters at ``digits`` significant
    digits; None when plain digits are as short."""
    xs = [v for v in values if v is not None and math.isfinite(v) and v != 0]
    if not xs:
        return None

    def cost(e: int) -> tuple[int, int]:
        shown = [_si_number(v / 10.0 ** e, digits) for v in xs]
        return (sum(len(t) + (9 if "e" in t else 0) for t in shown), abs(e))

    top = 3 * math.floor(math.log10(max(abs(v) for v in xs)) / 3)
    best = min([0, *range(top - 3, top + 1, 3)], key=cost)
    return best or None


def _digits_of(text: str) -> tuple[int, int, int]:
    """Integer digits, decimals and exponent digits of a plain number string."""
    mant, _, exp = text.partition("e")
    mant = mant.lstrip("-")
    i, _, d = mant.partition(".")
    d = d.split("(")[0]
    return len(i), len(d), len(exp.lstrip("-")) if exp else 0


def _si_number(v: float, digits: int) -> str:
    """``v`` to ``digits`` significant digits as siunitx input (``6.62e-4``, ``0.0853``)."""
    mant, exp = number_parts(v, "sig", digits)
    return mant if exp is None else f"{mant}e{exp}"


def _with_error(v: float, se: float | None) -> str:
    """``3.21(31)``: ``v`` rounded to the second significant digit of ``se``."""
    if se is None or not math.isfinite(se) or se <= 0:
        return _si_number(v, 4)
    dec = max(0, 1 - math.floor(math.log10(se)))
    err = round(se * 10 ** dec)
    if err >= 100:  # rounding carried into a third digit
        dec = max(0, dec - 1)
        err = round(se * 10 ** dec)
    return f"{v:.{dec}f}({err})"


@dataclass(frozen=True)
class _Set:
    """One column as set: its spec, alignment, header, unit and cells."""

    align: str
    header: str
    unit: str
    cells: list[str]
    width_chars: int


def _set_column(table: Table, spec: TexColumn) -> _Set:
    keys = [c.key for c in table.columns]
    col: Column = table.columns[keys.index(spec.key)]
    values = [row[keys.index(spec.key)] for row in table.rows]
    header = spec.header if spec.header is not None else (col.latex or escape(col.label))
    unit = spec.unit if spec.unit is not None else unit_tex(col.unit)
    if col.latex is not None and spec.header is None and spec.unit is None and col.unit:
        header = re.sub(r"\s*\([^()]*\)\s*$", "", col.latex)  # "(unit)" goes in the unit row
    digits = spec.digits if spec.digits is not None else col.digits
    if col.fmt in ("text", "bool"):
        cells = [("--" if v is None else str(v)) if spec.raw else _text_cell(v, col)
                 for v in values]
        width = max([len(_visible(c)) for c in [*cells, header, unit]], default=1)
        return _Set("l", header, unit, cells, width)
    flat: list[float] = []
    for v in values:
        if isinstance(v, (tuple, list)):
            flat += [float(x) for x in v if x is not None]
        elif isinstance(v, (int, float)) and not isinstance(v, bool):
            flat.append(float(v))
    scale = auto_scale(flat) if isinstance(spec.scale, str) else spec.scale  # str: "auto"
    if col.fmt in ("int", "fixed"):
        scale = None
    factor = 10.0 ** (scale or 0)
    if scale and spec.scale_in_unit:
        unit = f"$10^{{{scale}}}$" + (f"\\,{unit}" if unit else "")
    errs = None
    if spec.uncertainty is not None:
        errs = [row[keys.index(spec.uncertainty)] for row in table.rows]
    if col.fmt == "interval":
        cells = []
        for v in values:
            if v is None:
                cells.append("--")
                continue
            lo, hi = (_si_number(x / factor, digits) for x in v)
            cells.append(f"[\\num{{{lo}}}, \\num{{{hi}}}]")
        width = max([len(_visible(c)) for c in [*cells, header, unit]], default=1)
        return _Set("r", header, unit, cells, width)
    nums: list[str | None] = []
    for i, v in enumerate(values):
        if v is None or isinstance(v, str) or not math.isfinite(float(v)):
            nums.append(None)
        elif col.fmt == "int":
            nums.append(f"{round(float(v)):d}")
        elif col.fmt == "fixed":
            nums.append(f"{float(v):.{digits}f}")
        elif errs is not None and errs[i] is not None:
            nums.append(_with_error(float(v) / factor, float(errs[i]) / factor))
        else:
            nums.append(_si_number(float(v) / factor, digits))
    parts = [_digits_of(n) for n in nums if n is not None]
    ints = max([p[0] for p in parts], default=1)
    decs = max([p[1] for p in parts], default=0)
    exps = max([p[2] for p in parts], default=0)
    neg = any(n.startswith("-") for n in nums if n is not None)
    neg_exp = any("e-" in n for n in nums if n is not None)
    errd = max([len(n.split("(")[1]) - 1 for n in nums if n is not None and "(" in n],
               default=0)
    fmt = f"{'-' if neg else ''}{ints}" + (f".{decs}" if decs else "")
    if errd:
        fmt += f"({errd})"
    if exps:
        fmt += f"e{'-' if neg_exp else ''}{exps}"
    cells = [n if n is not None else "{--}" if not isinstance(v, str) else "{" + escape(v) + "}"
             for n, v in zip(nums, values, strict=True)]
    width_num = ints + decs + (1 if decs else 0) + (errd + 2 if errd else 0) + (
        exps + 5 if exps else 0) + (1 if neg else 0)
    width = max([width_num, len(_visible(header)), len(_visible(unit))])
    return _Set(f"S[table-format={fmt},group-digits=none]", "{" + header + "}",
                "{" + unit + "}" if unit else "", cells, width)


def _visible(tex: str) -> str:
    """Roughly the characters a piece of LaTeX prints (for the width estimate)."""
    s = re.sub(r"\\(?:num|si|textsuperscript|mathrm|text|overline|dot)\b", "", tex)
    s = re.sub(r"\\(?:textless|textgreater|textbackslash|textmu|textasciitilde|"
               r"textasciicircum)\{\}", "x", s)
    s = re.sub(r"\\[A-Za-z]+", "", s.replace(r"\_", "x"))
    s = re.sub(r"\^\{?[-0-9]+\}?", "x", s)  # a superscript is narrow
    return re.sub(r"[{}$\\_]", "", s)


def _text_cell(v: Any, column: Column) -> str:
    if v is None:
        return "--"
    if column.fmt == "bool":
        return "yes" if v else "\\textbf{no}"
    if column.key == "symbol":
        sym = latex_symbol(str(v))
        if sym is not None:
            return sym
    return escape(str(v))


def cell(v: Any, column: Column) -> str:
    """One cell's LaTeX (math-mode numbers; see :func:`booktabs` for the column layout)."""
    if v is None:
        return "--"
    if column.fmt == "text" or isinstance(v, str) or column.fmt == "bool":
        return _text_cell(v, column)
    if column.fmt == "interval":
        lo, hi = v
        return f"[{number(lo, 'sig', column.digits)}, {number(hi, 'sig', column.digits)}]"
    return number(float(v), column.fmt, column.digits)


def header(column: Column) -> str:
    """A column header: its LaTeX form when given, else the escaped label and unit."""
    if column.latex is not None:
        return column.latex
    return escape(column.header)


def natural_width_pt(sets: Sequence[_Set]) -> float:
    """An estimate of a tabular's width (pt) in :data:`FONT` (``@{}`` at both ends)."""
    return sum(s.width_chars * _CHAR_PT for s in sets) + 2 * _TABCOLSEP_PT * (len(sets) - 1)


def booktabs(table: Table, label: str | None = None, wide: bool | None = None,
             columns: Sequence[str | TexColumn] | None = None, caption: str | None = None,
             notes: Sequence[str] | None = None, caption_tex: str | None = None) -> str:
    """A complete ``table`` (or ``table*``) environment with booktabs rules.

    Args:
        table: the table.
        label: ``\\label`` key (default ``tab:<id>``).
        wide: span both columns (``table*``); None: when it would not fit one column.
        columns: the columns to include, in order (keys or :class:`TexColumn`; default all).
        caption: caption text (default: the table's title), escaped.
        caption_tex: the caption as LaTeX (instead of ``caption``).
        notes: LaTeX notes under the table (default: the table's notes, escaped).
    """
    specs = [c if isinstance(c, TexColumn) else TexColumn(c)
             for c in (columns or [c.key for c in table.columns])]
    sets = [_set_column(table, s) for s in specs]
    estimate_pt = natural_width_pt(sets)
    if wide is None:
        wide = estimate_pt > 0.985 * COLUMN_WIDTH_PT
    env = "table*" if wide else "table"
    align = "".join(s.align for s in sets)
    lines = [
        f"\\begin{{{env}}}[tbp]",
        "\\centering",
        f"\\caption{{{caption_tex or escape(caption or table.title)}}}",
        f"\\label{{{label or 'tab:' + table.id}}}",
        FONT,
        f"\\setlength{{\\tabcolsep}}{{{_TABCOLSEP_PT:g}pt}}",
        f"\\begin{{tabular}}{{@{{}}{align}@{{}}}}",
        "\\toprule",
        " & ".join(s.header for s in sets) + r" \\",
    ]
    if any(s.unit for s in sets):
        lines.append(" & ".join(s.unit for s in sets) + r" \\")
    lines.append("\\midrule")
    for r in range(len(table.rows)):
        if r in table.emphasis and (r - 1) not in table.emphasis and r > 0:
            lines.append("\\midrule")
        lines.append(" & ".join(s.cells[r] for s in sets) + r" \\")
    lines += ["\\bottomrule", "\\end{tabular}"]
    shown = list(notes) if notes is not None else [escape(n) for n in table.notes]
    if shown:
        lines.append("\\par\\smallskip\\parbox{\\linewidth}{\\raggedright\\scriptsize "
                     + " ".join(shown) + "}")
    lines += [f"\\end{{{env}}}", ""]
    return "\n".join(lines)
