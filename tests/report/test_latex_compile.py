"""The paper exports compile in the paper's layout: every table (``\\input``) and figure
(``\\includegraphics`` of its PDF) in a two-column document with 3.5 in columns and a
7.16 in text width, with no overfull box, no float larger than the page and no LaTeX error.

Needs pdflatex with booktabs and siunitx (Debian: texlive-latex-recommended and
texlive-science; ``make latex`` installs them as root); skips with a message otherwise.
"""

from __future__ import annotations

import json

import pytest
from latex_check import COLUMN_WIDTH_IN, TEXT_WIDTH_IN, compile_paper, missing, parse_log, report

PT_PER_IN = 72.27
WHY = missing()
needs_latex = pytest.mark.skipif(WHY is not None, reason=WHY or "")


@pytest.fixture(scope="module")
def compiled(built, tmp_path_factory):
    return compile_paper(built / "paper", tmp_path_factory.mktemp("latex"))


def test_the_log_parser_attributes_overflows_and_errors_to_their_export():
    log = "\n".join([
        "COLUMNWIDTH=252.94499pt", "TEXTWIDTH=517.45312pt",
        "EXPORT-BEGIN table_a.tex", r"Overfull \hbox (217.3pt too wide) in alignment at lines 9--15",
        "EXPORT-END table_a.tex",
        "EXPORT-BEGIN fig_b.pdf", r"Overfull \vbox (3.5pt too high) has occurred while \output",
        "LaTeX Warning: Float too large for page by 12.25pt on input line 40.",
        "EXPORT-END fig_b.pdf",
        "EXPORT-BEGIN table_c.tex", r"Underfull \hbox (badness 10000) in paragraph",
        "! Undefined control sequence.", r"l.3 \foo", "",
    ])
    problems, col, txt = parse_log(log)
    assert (col, txt) == (252.94499, 517.45312)
    assert [(p.export, p.kind, p.pt) for p in problems] == [
        ("table_a.tex", "hbox", 217.3), ("fig_b.pdf", "vbox", 3.5), ("fig_b.pdf", "float", 12.25),
        ("table_c.tex", "error", None)]
    assert r"l.3 \foo" in problems[-1].line


@needs_latex
def test_the_document_has_the_ieee_column_and_text_widths(compiled):
    assert compiled.column_pt == pytest.approx(COLUMN_WIDTH_IN * PT_PER_IN, abs=0.01)
    assert compiled.text_pt == pytest.approx(TEXT_WIDTH_IN * PT_PER_IN, abs=0.01)


@needs_latex
def test_every_export_is_compiled(compiled, built):
    man = json.loads((built / "paper" / "MANIFEST.json").read_text())
    wanted = [f["name"] for f in man["files"] if f["name"].endswith((".tex", ".pdf"))]
    assert list(compiled.inputs) == wanted
    assert any(n.endswith(".tex") for n in wanted) and any(n.endswith(".pdf") for n in wanted)
    for name in wanted:  # each export was reached and typeset
        assert f"EXPORT-END {name}" in compiled.log, f"{name} was not reached:\n" + report(
            compiled)


@needs_latex
def test_every_export_fits_without_overflow_or_error(compiled):
    assert compiled.returncode == 0 and not compiled.problems, (
        "paper exports overflow the two-column layout (3.5 in column, 7.16 in text width):\n"
        + report(compiled))


@needs_latex
def test_an_overfull_table_is_caught(tmp_path):
    """The check can fail: a table wider than its column is reported by how much."""
    paper = tmp_path / "paper"
    paper.mkdir()
    wide = "x" * 80
    (paper / "table_wide.tex").write_text(
        "\\begin{table}[tbp]\\centering\\begin{tabular}{ll}\\toprule\n"
        f"\\texttt{{{wide}}} & a \\\\\n\\bottomrule\\end{{tabular}}\\end{{table}}\n")
    (paper / "MANIFEST.json").write_text(json.dumps({"files": [{"name": "table_wide.tex"}]}))
    result = compile_paper(paper, tmp_path / "work")
    # 80 + 1 characters of 5.25 pt (10 pt typewriter) and the column separation
    assert result.overflow_pt("table_wide.tex") > 80 * 5.0 - COLUMN_WIDTH_IN * PT_PER_IN
    assert [p.kind for p in result.problems] == ["hbox"]
