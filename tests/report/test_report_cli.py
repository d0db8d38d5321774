"""The three report commands end to end on the fixture campaign, and their error paths."""

from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path

import pytest

from pipeline.cli import main

XSS = "<script>alert(1)</script>"


def test_pages_and_sidecars_are_written(built, labweek):
    pages = sorted(p.name for p in (built / "runs").glob("*.html"))
    assert len(pages) == 6 and "hydrostatic_1.html" in pages
    side = json.loads((built / "index.html.provenance.json").read_text())
    assert side["stage"] == "report-campaign"
    listed = {Path(i["path"]).name: i["sha256"] for i in side["inputs"]}
    summary = labweek.processed / "labweek" / "summary.json"
    assert listed["summary.json"] == hashlib.sha256(summary.read_bytes()).hexdigest()
    page = (built / "index.html").read_text()
    assert side["created_utc"] in page                 # the page shows its sidecar's record
    assert not list(built.rglob(".*.tmp"))             # atomic writes leave no temporaries


def test_paper_manifest_lists_every_export_with_its_hash(built):
    man = json.loads((built / "paper" / "MANIFEST.json").read_text())
    names = {f["name"] for f in man["files"]}
    assert {"table_mse.tex", "table_thrust.tex", "fig_thrust.pdf", "fig_thrust.svg",
            "table_params-vehicles.tex", "fig_overlay_hydrostatic_1_A.pdf"} <= names
    assert len([n for n in names if n.startswith("fig_overlay_") and n.endswith(".pdf")]) == 8
    for f in man["files"]:
        data = (built / "paper" / f["name"]).read_bytes()
        assert hashlib.sha256(data).hexdigest() == f["sha256"] and len(data) == f["bytes"]
        if f["name"].endswith(".pdf"):
            assert data.startswith(b"%PDF")
    sizes = {f["name"]: f["size_in"] for f in man["files"] if "size_in" in f}
    assert sizes["fig_thrust.pdf"][0] == pytest.approx(3.5)
    assert sizes["fig_overlay_hydrostatic_1_A.svg"][0] == pytest.approx(7.16)
    assert man["provenance"]["stage"] == "report-paper"


def test_paper_exports_are_deterministic(built, labweek):
    """Tables and figures made again from the same inputs have the MANIFEST's hashes."""
    from pipeline.core.manifest import load_campaign
    from pipeline.report import joint_loads
    from pipeline.report.inputs import load_campaign_data, load_run
    from pipeline.report.paper_exports import paper_figures, paper_tables

    c = load_campaign(labweek.manifest)
    cdata = load_campaign_data(c, labweek.processed)
    largest = joint_loads.largest_run(cdata.joint_peaks)  # its joint-load figure
    again = [*paper_tables(cdata),
             *paper_figures(cdata, [load_run(c, c.runs[r], labweek.processed)
                                    for r in dict.fromkeys(("hydrostatic_1", largest))])]
    listed = {f["name"]: f["sha256"] for f in
              json.loads((built / "paper" / "MANIFEST.json").read_text())["files"]}
    # MSE, MSE steps, thrust, joint loads, params; figs (PDF, SVG and their data as CSV):
    # thrust, overlays, joint loads
    n_overlays = 3 * (2 if largest == "hydrostatic_1" else 4)
    assert len(again) == 3 + 2 + 3 + 2 + 3 * 2 + 3 + n_overlays + 3
    for e in again:
        assert listed[e.name] == e.sha256, e.name


def _broken_copy(labweek, tmp_path) -> tuple[Path, Path]:
    root = tmp_path / "copy"
    shutil.copytree(labweek.root / "raw", root / "raw")
    shutil.copytree(labweek.processed, root / "processed")
    return root / "raw" / "labweek" / "campaign.toml", root / "processed"


def _one_error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    return err[0]


def test_missing_comparison_is_one_line_and_exit_2(labweek, tmp_path, capsys):
    manifest, processed = _broken_copy(labweek, tmp_path)
    (processed / "labweek" / "hydrostatic_1" / "comparison.json").unlink()
    out = tmp_path / "r" / "h.html"
    assert main(["report-run", str(manifest), "hydrostatic_1", "--processed", str(processed),
                 "--out", str(out)]) == 2
    line = _one_error_line(capsys)
    assert line.startswith("error: ") and "comparison.json: file not found" in line
    assert not out.exists()


def test_malformed_comparison_is_one_line_and_exit_2(labweek, tmp_path, capsys):
    manifest, processed = _broken_copy(labweek, tmp_path)
    p = processed / "labweek" / "hydrostatic_2" / "comparison.json"
    doc = json.loads(p.read_text())
    doc["channels"] = ["A.x"]
    p.write_text(json.dumps(doc))
    assert main(["report-run", str(manifest), "hydrostatic_2", "--processed", str(processed),
                 "--out", str(tmp_path / "h.html")]) == 2
    line = _one_error_line(capsys)
    assert "hydrostatic_2/comparison.json: channels: expected a JSON object, got list" in line
    del doc["schema_version"]
    doc["channels"] = {}
    p.write_text(json.dumps(doc))
    assert main(["report-run", str(manifest), "hydrostatic_2", "--processed", str(processed),
                 "--out", str(tmp_path / "h.html")]) == 2
    assert "comparison.json: a comparison document of schema_version none" in \
        _one_error_line(capsys)
    assert not (tmp_path / "h.html").exists()
    p.write_text("{not json")
    assert main(["report-campaign", str(manifest), "--processed", str(processed),
                 "--out", str(tmp_path / "index.html")]) == 2
    assert "comparison.json: not valid JSON" in _one_error_line(capsys)
    assert not (tmp_path / "index.html").exists()


def test_bad_fit_and_bad_vehicle_file_are_one_line(labweek, tmp_path, capsys):
    manifest, processed = _broken_copy(labweek, tmp_path)
    fit = processed / "labweek" / "thrust_small" / "thrust_fit.json"
    doc = json.loads(fit.read_text())
    doc["K_Q"] = "big"
    fit.write_text(json.dumps(doc))
    assert main(["report-campaign", str(manifest), "--processed", str(processed),
                 "--out", str(tmp_path / "index.html")]) == 2
    assert "'K_Q' must be a number, got str" in _one_error_line(capsys)
    doc["K_Q"] = 2e-4
    fit.write_text(json.dumps(doc))
    # an unreadable vehicle file no longer stops the campaign pages:
    # the vehicles table shows it with its error; the runs that simulate with it fail on it
    (manifest.parent / "vehicles" / "small.toml").write_text("mass = [")
    assert main(["report-campaign", str(manifest), "--processed", str(processed),
                 "--out", str(tmp_path / "index.html")]) == 0
    page = (tmp_path / "index.html").read_text()
    assert "small.toml (not used:" in page and "not valid TOML" in page


def test_unknown_run_and_wrong_suffix(labweek, tmp_path, capsys):
    assert main(["report-run", str(labweek.manifest), "nope", "--processed",
                 str(labweek.processed), "--out", str(tmp_path / "x.html")]) == 2
    assert "no run named 'nope'" in _one_error_line(capsys)
    assert main(["report-campaign", str(labweek.manifest), "--processed",
                 str(labweek.processed), "--out", str(tmp_path / "index.htm")]) == 2
    assert "the output must be a .html file" in _one_error_line(capsys)


def test_make_rules_rebuild_only_what_depends_on_a_run(labweek, project_root):
    """A run page depends on its own processed files and the manifest (and the report's
    sources), never on another run's; the index and paper exports depend on the summary."""
    from pipeline.core.layout import run_paths
    from pipeline.core.manifest import load_campaign
    from pipeline.rules.makerules import campaign_rules

    c = load_campaign(labweek.manifest)
    lines, _targets = campaign_rules(c, project_root)
    rules = {ln.split(": ", 1)[0]: ln.split(": ", 1)[1] for ln in lines
             if ": " in ln and not ln.startswith(("\t", "#", ".PHONY"))}
    page = next(t for t in rules if t.endswith("runs/hydrostatic_1.html"))
    deps = rules[page].split()
    own = run_paths(c, c.runs["hydrostatic_1"], "processed")
    assert {own.comparison, own.sim, own.mocap_filtered} <= set(deps)
    assert not [d for d in deps if d.startswith("processed/") and "/hydrostatic_1/" not in d]
    assert "$(SRC_REPORT)" in deps
    index = next(t for t in rules if t.endswith("labweek/index.html"))
    assert "processed/labweek/summary.json" in rules[index].split()
