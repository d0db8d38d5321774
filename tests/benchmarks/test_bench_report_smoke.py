"""Smoke tests of benchmarks/bench_report.py's pieces (no timing, no old worktree)."""

from __future__ import annotations

import sys
from pathlib import Path

BENCH = Path(__file__).resolve().parents[2] / "benchmarks"
sys.path.insert(0, str(BENCH))

import bench_report  # noqa: E402


def test_the_commands_are_the_three_report_commands(tmp_path):
    cmds = bench_report.commands(Path("m.toml"), Path("proc"), tmp_path)
    assert [c[0] for c in cmds.values()] == ["report-paper", "report-campaign", "report-run"]
    assert all("--out" in c and "--processed" in c for c in cmds.values())


def test_compare_paper_names_a_differing_table(tmp_path):
    old, new = tmp_path / "old", tmp_path / "new"
    for d in (old, new):
        d.mkdir()
        (d / "fig.svg").write_text(f"<svg>{d.name}</svg>")        # figures may differ
        (d / "t.csv").write_text("a\n1\n")
        (d / "t.csv.provenance.json").write_text(d.name)
    assert bench_report.compare_paper(old, new)["tables_identical"]
    (new / "t.tex").write_text("x")
    assert not bench_report.compare_paper(old, new)["same_files"]
    (old / "t.tex").write_text("y")
    check = bench_report.compare_paper(old, new)
    assert check["same_files"] and check["tables_differing"] == ["t.tex"]
