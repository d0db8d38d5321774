"""Compile paper exports in a two-column IEEE-sized document and read the overflows off the log.

The document is ``\\documentclass[10pt,twocolumn]{article}`` with a 7.16 in text width and
3.5 in columns (the IEEE layout :mod:`pipeline.report.figures` sizes the figures for), with
booktabs, siunitx and graphicx. Each export is set between two ``\\typeout`` markers, so a
box that overflows is attributed to the export that made it. Used by
tests/report/test_latex_compile.py; run as a script to measure a paper folder::

    python tests/report/latex_check.py reports/demo/paper
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

COLUMN_WIDTH_IN = 3.5
TEXT_WIDTH_IN = 7.16
PACKAGES = ("geometry", "booktabs", "siunitx", "graphicx", "amsmath")
MARK = "EXPORT"

PREAMBLE = rf"""\documentclass[10pt,twocolumn]{{article}}
\usepackage[letterpaper,textwidth={TEXT_WIDTH_IN}in,columnsep={TEXT_WIDTH_IN
                                                                 - 2 * COLUMN_WIDTH_IN:.2f}in,
  textheight=9.5in,centering]{{geometry}}
\usepackage[T1]{{fontenc}}
\usepackage{{amsmath}}
\usepackage{{booktabs}}
\usepackage{{siunitx}}
\usepackage{{graphicx}}
\begin{{document}}
\typeout{{COLUMNWIDTH=\the\columnwidth}}
\typeout{{TEXTWIDTH=\the\textwidth}}
"""


@dataclass(frozen=True)
class Problem:
    """One overflow or error in the log, with the export it came from."""

    export: str
    kind: str  # "hbox", "vbox", "float", "error"
    pt: float | None
    line: str


@dataclass(frozen=True)
class Result:
    """A compile: the problems found, the widths LaTeX used (pt), the log."""

    problems: tuple[Problem, ...]
    column_pt: float | None
    text_pt: float | None
    returncode: int
    log: str
    inputs: tuple[str, ...] = field(default_factory=tuple)

    def overflow_pt(self, export: str) -> float:
        """The largest box overflow of one export (0 when it fits)."""
        return max([p.pt or 0.0 for p in self.problems if p.export == export], default=0.0)


def missing() -> str | None:
    """Why the exports cannot be compiled here (None when they can)."""
    if shutil.which("pdflatex") is None:
        return ("pdflatex not found: install texlive-latex-recommended and texlive-science "
                "(`make latex` as root)")
    if shutil.which("kpsewhich") is None:
        return "kpsewhich not found (an incomplete TeX installation)"
    for pkg in PACKAGES:
        found = subprocess.run(["kpsewhich", f"{pkg}.sty"], capture_output=True, text=True)
        if not found.stdout.strip():
            return (f"LaTeX package {pkg}.sty not found: install texlive-latex-recommended "
                    "and texlive-science (`make latex` as root)")
    return None


def figure_env(width_in: float) -> str:
    """``figure`` for a figure that fits a column, ``figure*`` otherwise."""
    return "figure" if width_in <= COLUMN_WIDTH_IN + 1e-9 else "figure*"


def document(paper: Path) -> tuple[str, list[str]]:
    """The test document for every export of a paper folder, and the export names in order.

    Tables are set with ``\\input`` (each declares its own table or table*), figures with
    ``\\includegraphics`` at their natural size in a figure (column) or figure* (full
    width) chosen by their width in MANIFEST.json.
    """
    man = json.loads((paper / "MANIFEST.json").read_text())
    body, names = [], []
    for f in man["files"]:
        name = f["name"]
        if name.endswith(".tex"):
            chunk = rf"\input{{{name}}}"
        elif name.endswith(".pdf"):
            env = figure_env(float(f["size_in"][0]))
            chunk = (rf"\begin{{{env}}}[tbp]\centering\includegraphics{{{name}}}"
                     rf"\caption{{{name.replace('_', '-')}}}\end{{{env}}}")
        else:
            continue
        names.append(name)
        body += [rf"\typeout{{{MARK}-BEGIN {name}}}", chunk, rf"\typeout{{{MARK}-END {name}}}",
                 r"\clearpage"]
    return PREAMBLE + "\n".join(body) + "\n\\end{document}\n", names


_OVERFULL = re.compile(r"^Overfull \\(hbox|vbox) \(([\d.]+)pt too (?:wide|high)\)")
_FLOAT = re.compile(r"Float too large for page by ([\d.]+)pt")
_MARK = re.compile(rf"^{MARK}-(BEGIN|END) (\S+)")


def parse_log(log: str) -> tuple[list[Problem], float | None, float | None]:
    """The overfull boxes, too-large floats and errors of a log, by export."""
    problems: list[Problem] = []
    current = "(preamble)"
    widths: dict[str, float] = {}
    lines = log.splitlines()
    for i, line in enumerate(lines):
        m = _MARK.match(line)
        if m:
            current = m.group(2) if m.group(1) == "BEGIN" else "(between exports)"
            continue
        w = re.match(r"^(COLUMNWIDTH|TEXTWIDTH)=([\d.]+)pt", line)
        if w:
            widths[w.group(1)] = float(w.group(2))
            continue
        m = _OVERFULL.match(line)
        if m:
            problems.append(Problem(current, m.group(1), float(m.group(2)), line))
            continue
        m = _FLOAT.search(line)
        if m:
            problems.append(Problem(current, "float", float(m.group(1)), line))
            continue
        if line.startswith("! "):
            context = " ".join(s.strip() for s in lines[i:i + 3])
            problems.append(Problem(current, "error", None, context))
    return problems, widths.get("COLUMNWIDTH"), widths.get("TEXTWIDTH")


def compile_paper(paper: Path, workdir: Path) -> Result:
    """Compile every export of ``paper`` in ``workdir`` (pdflatex, nonstop, halt on error)."""
    workdir.mkdir(parents=True, exist_ok=True)
    for f in paper.iterdir():
        if f.suffix in (".tex", ".pdf"):
            shutil.copy(f, workdir / f.name)
    text, names = document(paper)
    (workdir / "check.tex").write_text(text)
    env = {**os.environ, "max_print_line": "100000", "openout_any": "p"}
    proc = subprocess.run(["pdflatex", "-interaction=nonstopmode", "-halt-on-error",
                           "-no-shell-escape", "check.tex"], cwd=workdir, env=env,
                          capture_output=True, text=True, timeout=300)
    log_path = workdir / "check.log"
    log = log_path.read_text(errors="replace") if log_path.exists() else proc.stdout
    problems, col, txt = parse_log(log)
    if proc.returncode != 0 and not any(p.kind == "error" for p in problems):
        problems.append(Problem("(document)", "error", None,
                                f"pdflatex exited with status {proc.returncode}"))
    return Result(tuple(problems), col, txt, proc.returncode, log, tuple(names))


def report(result: Result) -> str:
    """One line per problem: the export, what overflowed and by how many pt."""
    out = []
    for p in result.problems:
        amount = f" by {p.pt:g} pt" if p.pt is not None else ""
        out.append(f"{p.export}: {p.kind}{amount}: {p.line}")
    return "\n".join(out)


def main(argv: Sequence[str]) -> int:
    import tempfile

    paper = Path(argv[0])
    why = missing()
    if why:
        print(why)
        return 2
    with tempfile.TemporaryDirectory() as tmp:
        result = compile_paper(paper, Path(tmp))
    print(f"columnwidth {result.column_pt} pt, textwidth {result.text_pt} pt, "
          f"pdflatex status {result.returncode}")
    for name in result.inputs:
        print(f"{name:48s} overflow {result.overflow_pt(name):7.2f} pt")
    text = report(result)
    if text:
        print(text)
    return 1 if result.problems else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
