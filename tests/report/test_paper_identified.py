"""The identified-parameter export (:mod:`pipeline.report.paper_identified`) fits one column of
a two-column letter-size article with 0.75 in margins (narrower than IEEE's 3.5 in), and
carries the held / conditional / not-adequate / bound / prior marks as notes.

The document is generated here (the demo's 37 parameters: its names, units, statuses and
notes, values of the same magnitudes); compiling needs pdflatex with booktabs and siunitx
(``make latex``), else the compile tests skip.
"""

from __future__ import annotations

import os
import re
import subprocess

import pytest
from latex_check import missing

from pipeline.report.paper_identified import identified, rows_of, run_verdicts

WHY = missing()
needs_latex = pytest.mark.skipif(WHY is not None, reason=WHY or "")

PREAMBLE = r"""\documentclass[twocolumn]{article}
\usepackage[letterpaper,margin=0.75in]{geometry}
\usepackage[T1]{fontenc}
\usepackage{amsmath}
\usepackage{booktabs}
\usepackage{siunitx}
\begin{document}
\typeout{COLUMNWIDTH=\the\columnwidth}
"""


def _p(name, unit, nominal, estimate, sd=None, status="fitted", note=None, ci=None):
    entry = {"name": name, "unit": unit, "nominal": nominal, "estimate": estimate,
             "sd": sd, "status": status, "scope": "run" if name.startswith("runs.") else
             "vehicle"}
    if sd is not None:
        entry["ci95"] = ci or [estimate - 1.959964 * sd, estimate + 1.959964 * sd]
    if note:
        entry["note"] = note
    return entry


PRIOR = "32 prior sd from its prior 0 +- 0.00244 deg: may absorb an effect the model lacks"


def demo_like(adequacy=None, asymmetric=False):
    """An identification document shaped as the demo's (3 vehicles, 5 training runs)."""
    ps = [_p("sphere.linear_damping.K_p", "N m s/rad", 0.048, 0.02893, 1.7e-4),
          _p("sphere.quadratic_damping.K_pp", "N m s^2/rad^2", 0.0082, 0.0082,
             status="held: moves with sphere.linear_damping.K_p at r = -0.983 (|r| > 0.95)"),
          _p("sphere.inertia.xx", "kg m^2", 0.13, 0.1062, 1.4e-4)]
    for i in (1, 2, 3):
        ps += [_p(f"runs.hydrostatic_{i}.alignment.time_shift_s", "s", 0.0, 0.0024, 6.5e-4),
               _p(f"runs.hydrostatic_{i}.initial.roll_deg", "deg", 0.0, -0.113, 0.021,
                  note=PRIOR)]
    for run, v in (("hydrodynamic_identical", "standard"), ("hydrodynamic_small", "small")):
        for k, u, e, s in (("tilt_x_deg", "deg", -0.08, 0.19), ("tilt_y_deg", "deg", -0.22, 0.27),
                           ("yaw_deg", "deg", -0.42, 0.11), ("shift_x_m", "m", 0.0114, 0.0049),
                           ("shift_y_m", "m", 0.0045, 0.0025), ("shift_z_m", "m", 7.6e-4, 6.8e-4)):
            ps.append(_p(f"runs.{run}.alignment.{k}", u, 0.0, e, s, note=PRIOR))
        ps += [_p(f"{v}.linear_damping.X_u", "N s/m", 0.61, 0.61,
                  status=f"held: moves with {v}.quadratic_damping.X_uu at r = -0.998 "
                         "(|r| > 0.95)"),
               _p(f"{v}.quadratic_damping.X_uu", "N s^2/m^2", 3.8, 6.521, 0.044),
               _p(f"{v}.linear_damping.N_r", "N m s/rad", 0.0764, 0.0, 0.033,
                  note="at a bound: the interval is not a reliable summary"),
               _p(f"{v}.quadratic_damping.N_rr", "N m s^2/rad^2", 0.108, 0.108,
                  status=f"held: moves with {v}.linear_damping.N_r at r = +1.000 (|r| > 0.95)"),
               _p(f"runs.{run}.A.T1.yaw_deg", "deg", 0.0, 3.20, 0.18),
               _p(f"runs.{run}.A.T1.pitch_deg", "deg", 0.0, -2.54, 0.79),
               _p(f"runs.{run}.B.T1.yaw_deg", "deg", 0.0, 0.0,
                  status=f"held: moves with runs.{run}.A.T1.yaw_deg at r = +1.000 (|r| > 0.95)"),
               _p(f"runs.{run}.B.T1.pitch_deg", "deg", 0.0, -1.60, 0.23,
                  ci=[-2.1, -1.25] if asymmetric else None)]
    doc = {"parameters": ps,
           "training_runs": ["hydrostatic_1", "hydrostatic_2", "hydrostatic_3",
                             "hydrodynamic_identical", "hydrodynamic_small"],
           "validation_runs": ["hydrostatic_4", "hydrostatic_5"]}
    if adequacy is not None:
        doc["adequacy"] = adequacy
    return doc


def compile_table(text: str, tmp_path) -> tuple[str, float, float]:
    """(log, \\columnwidth, the tabular's width), pt: the export set as it is, then its
    tabular alone in a box that is measured."""
    (tmp_path / "table_identified.tex").write_text(text)
    tabular = text[text.index("\\begin{tabular}"):text.index("\\end{tabular}")
                   + len("\\end{tabular}")]
    doc = PREAMBLE + "\\input{table_identified.tex}\n\\clearpage\n" + (
        "\\sbox0{\\footnotesize\\setlength{\\tabcolsep}{3pt}"
        "\\sisetup{uncertainty-mode=compact}" + tabular + "}\n"
        "\\typeout{TABLEWIDTH=\\the\\wd0}\n\\end{document}\n")
    (tmp_path / "check.tex").write_text(doc)
    proc = subprocess.run(["pdflatex", "-interaction=nonstopmode", "-halt-on-error",
                           "-no-shell-escape", "check.tex"], cwd=tmp_path,
                          capture_output=True, text=True, timeout=300,
                          env={**os.environ, "max_print_line": "100000"})
    log = (tmp_path / "check.log").read_text(errors="replace")
    assert proc.returncode == 0, log[-3000:]
    column = float(re.search(r"COLUMNWIDTH=([\d.]+)pt", log).group(1))
    width = float(re.search(r"TABLEWIDTH=([\d.]+)pt", log).group(1))
    return log, column, width


@needs_latex
@pytest.mark.parametrize("asymmetric", [False, True])
def test_the_table_fits_a_column_of_a_two_column_letter_page(tmp_path, asymmetric):
    text = identified(demo_like(asymmetric=asymmetric))
    assert text.startswith("\\begin{table}[")  # one column, not table*
    log, column, width = compile_table(text, tmp_path)
    assert "Overfull \\hbox" not in log
    assert width <= column, f"the tabular is {width - column:.1f} pt wider than the column"
    assert column == pytest.approx((8.5 - 1.5) * 72.27 / 2 - 5.0, abs=0.5)  # 10 pt columnsep


@needs_latex
def test_the_check_sees_a_table_wider_than_the_column(tmp_path):
    """The measurement can fail: a unit 60 characters long makes the tabular too wide."""
    doc = demo_like()
    doc["parameters"][0]["unit"] = "N m s/rad " * 6
    text = identified(doc)
    assert text.startswith("\\begin{table*}")  # the estimate sends it across both columns
    _, column, width = compile_table(text, tmp_path)
    assert width > column


def test_the_marks_are_footnotes():
    doc = demo_like(adequacy={"hydrodynamic_small": {"adequate": False},
                              "hydrostatic_1": {"adequate": True}})
    text = identified(doc)
    notes = text[text.index("\\parbox"):]
    rows = {r.name: r for r in rows_of(doc)}
    assert rows["sphere.quadratic_damping.K_pp"].marks == ("h",)
    assert "moves with $K_{p}$ at $r = -0.983$" in notes
    # every fitted interval is conditional on the held values: one mark on the header
    assert "Identified\\textsuperscript{c}" in text
    assert "every fitted interval is conditional" in notes
    # a run the model misses: its own parameters and every vehicle parameter are marked
    assert "n" in rows["runs.hydrodynamic_small.A.T1.yaw_deg"].marks
    assert "n" in rows["sphere.linear_damping.K_p"].marks
    assert "n" not in rows["runs.hydrostatic_1.alignment.time_shift_s"].marks
    assert "not adequate" in notes and "hydrodynamic\\_small" in notes
    assert "b" in rows["standard.linear_damping.N_r"].marks
    assert "p" in rows["runs.hydrostatic_2.initial.roll_deg"].marks
    # abbreviations explained
    for what in ("event-time shift", "initial roll", "frame yaw", "thruster yaw misalignment"):
        assert what in notes
    # a symmetric interval is a note, an asymmetric one its limits beside the estimate
    assert "estimate $\\pm 1.96$ sd." in notes
    asym = identified(demo_like(asymmetric=True))
    assert "\\num{-1.6}$^{+\\num{0.35}}_{-\\num{0.5}}$" in asym
    assert "$x^{+a}_{-b}$" in asym


def test_an_interval_that_propagates_the_held_values_is_not_marked_conditional():
    doc = demo_like()
    for p in doc["parameters"]:
        p["conditional"] = False
    text = identified(doc)
    assert "textsuperscript{c}" not in text and "conditional" not in text


def test_verdicts_are_read_from_either_block():
    assert run_verdicts({"runs": {"a": {"adequate": False}, "b": {}}}) == {"a": False}
    assert run_verdicts({"adequacy": {"runs": {"a": {"adequate": True}}}}) == {"a": True}
    assert run_verdicts({}) == {}
