"""Table primitives: :class:`Column`, :class:`Table` of raw values, and their formatting.

A table holds raw values (floats, ints, strings, None); formatting for HTML, CSV and LaTeX
happens at the edges (:meth:`Table.cells`, :meth:`Table.to_csv`,
:mod:`pipeline.report.latex`), so every rendering shows the same numbers.
"""

from __future__ import annotations

import csv
import io
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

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


def number_parts(v: float, fmt: str = "sig", digits: int = 4) -> tuple[str, int | None]:
    """The digits of a number in format ``fmt`` (``sig``, ``sci``, ``fixed``, ``int``) and
    its power of ten (None when written without one); shared by the HTML and LaTeX tables."""
    if fmt == "int":
        return f"{round(v):d}", None
    if fmt == "fixed":
        return f"{v:.{digits}f}", None
    text = f"{v:.{digits}e}" if fmt == "sci" else f"{v:.{digits}g}"
    if "e" not in text:
        return text, None
    mant, exp = text.split("e")
    return mant, int(exp)


def format_number(v: float, fmt: str = "sig", digits: int = 4) -> str:
    """Human format of a number: ``0.0042``, ``3.123×10⁻²``; ``–`` for missing."""
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "–"
    mant, exp = number_parts(v, fmt, digits)
    if exp is None:
        return mant
    if fmt == "sci":
        mant = mant.rstrip("0").rstrip(".") if "." in mant else mant
    return f"{mant}×10{str(exp).translate(_SUPERSCRIPT)}"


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
