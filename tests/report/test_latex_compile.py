"""The paper exports compile in the paper's layout: every table (``\\input``) and figure
(``\\includegraphics`` of its PDF) in a two-column document with 3.5 in columns and a
7.16 in text width, with no overfull box, no float larger than the page and no LaTeX error.

Needs pdflatex with booktabs and siunitx (Debian: texlive-latex-recommended and
texlive-science; ``make latex`` installs them as root); skips with a message otherwise.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from latex_check import COLUMN_WIDTH_IN, TEXT_WIDTH_IN, compile_paper, missing, parse_log, report

from pipeline.report import latex, paper_tables, tables
from pipeline.report.table import Table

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


# --- the layout rules, proven on their own ------------------------------------------------


@pytest.mark.parametrize(("values", "scale"), [
    ([0.33, 1.54, 120.0], None),            # plain digits fit
    ([3.2e-2, 2.9e-2], -2),                 # all small: the largest's power
    ([2.4e-4, 2.0e-4, 1.6e-4], -4),
    ([5.0e4, 1.2e5], 5),                    # all large
    ([1.5e-5, 2.0], None),                  # five decades apart: scientific per cell
    ([], None), ([0.0, 0.0], None),
])
def test_auto_scale_picks_the_power_of_the_largest_value(values, scale):
    assert latex.auto_scale(values) == scale


def test_best_scale_is_a_multiple_of_three_and_avoids_exponents():
    assert latex.best_scale([3.3e-4, 4.7e-4, 2e-3, 1.54e-2]) == -3   # 0.33 .. 15.4
    assert latex.best_scale([9.8e-6, 1.4e-5]) == -6                  # 9.8, 14
    assert latex.best_scale([1.2, 15.0]) is None
    for values in ([3.3e-4, 2e-3], [7e-8, 5e-7], [2.5e4, 9e4]):
        assert latex.best_scale(values) % 3 == 0


@pytest.mark.parametrize(("v", "se", "text"), [
    (3.2123, 0.3104, "3.21(31)"), (2.5112, 0.25, "2.51(25)"), (14.0, 2.6, "14.0(26)"),
    (123.4, 12.0, "123(12)"), (0.5, 0.0996, "0.50(10)"), (3.0, None, "3"),
])
def test_standard_errors_are_two_digits_in_units_of_the_last(v, se, text):
    assert latex._with_error(v, se) == text
    if se is not None:  # the value and its error agree with the rounding of the error
        mant, err = text.rstrip(")").split("(")
        dec = len(mant.partition(".")[2])
        assert float(mant) == pytest.approx(v, abs=0.5 * 10 ** -dec)
        assert int(err) * 10 ** -dec == pytest.approx(se, rel=0.05)


def test_units_are_set_in_latex():
    assert latex.unit_tex("N/us^2") == r"N/\si{\micro s}$^2$"
    assert latex.unit_tex("N m s²/rad²") == r"N\,m\,s$^2$/rad$^2$"
    assert latex.unit_tex("") == ""


def _mse_campaign(n: int, seed: int) -> Table:
    """A Table II of ``n`` runs with MSEs spread over two decades (seeded)."""
    rng = np.random.default_rng(seed)
    names = [f"hydrostatic_run_{i + 1}" for i in range(n)]
    runs = {name: float(10 ** rng.uniform(-4.5, -2.5)) for name in names}
    summary = {"mse_table": {"metric": "primary", "unit": "rad^2", "runs": runs}}
    entries = [tables.MseEntry(k, "hydrostatic", v, v / 30, v / 3) for k, v in runs.items()]
    return tables.mse_table(summary, entries, order=names)


@needs_latex
@pytest.mark.parametrize("n", [2, 5, 8, 12])
def test_campaigns_of_any_size_fit_a_column_or_go_across_both(n, tmp_path):
    """The Table II layouts of larger campaigns switch to table* rather than overflow."""
    mse = _mse_campaign(n, seed=n)
    paper = tmp_path / "paper"
    paper.mkdir()
    texts = {"table_mse.tex": paper_tables.mse_wide(tables.mse_table_wide(mse), "rad^2"),
             "table_mse_runs.tex": paper_tables.mse_runs(mse, "tab:mse-runs")}
    for name, text in texts.items():
        (paper / name).write_text(text)
    (paper / "MANIFEST.json").write_text(json.dumps({"files": [{"name": k} for k in texts]}))
    result = compile_paper(paper, tmp_path / "work")
    assert result.returncode == 0 and not result.problems, report(result)
    if n <= 5:  # the paper's five runs fit its column, as its Table II does
        assert texts["table_mse.tex"].startswith("\\begin{table}[")
    if n >= 12:
        assert texts["table_mse.tex"].startswith("\\begin{table*}")
