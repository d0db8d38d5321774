"""The manifest's ``truth`` key on a small generated campaign (one free decay of
``reconflab synth --small``, through the CLI): the identification is byte-identical with and
without it, the identification page shows the truth beside the estimates, and a missing or
malformed truth file is one line naming the file and the key, exit 2, no page."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from pipeline.cli import main
from pipeline.core.layout import run_paths
from pipeline.core.manifest import load_campaign

pytestmark = pytest.mark.slow

TRUTH_LINE = 'truth = "truth.toml"\n'
#: one decay, the linear roll damping alone: the smallest identification the page shows
IDENTIFY = """
[identify]
training = ["hydrostatic_1"]
validation = []
max_evaluations = 8
[identify.parameters]
"sphere.linear_damping.K_p" = { bounds = [0.0, 0.5] }
"""


def _ok(*argv) -> None:
    assert main([str(a) for a in argv]) == 0, argv


@pytest.fixture(scope="module")
def decay(tmp_path_factory):
    """(campaign folder, processed folder) with hydrostatic_1 compared."""
    from pipeline.synth.campaign import generate_campaign
    from pipeline.synth.config import SynthConfig

    root = tmp_path_factory.mktemp("truth-key")
    camp = root / "c"
    generate_campaign(camp, 1, config=SynthConfig.small())
    man = camp / "campaign.toml"
    text = man.read_text()
    assert TRUTH_LINE in text  # the generator writes the key
    head, rest = text.split("\n[runs.hydrostatic_1]", 1)
    run = "[runs.hydrostatic_1]" + rest.split("\n[runs.", 1)[0].split("\n[identify]")[0]
    man.write_text(f"{head}\n{run}\n{IDENTIFY}")
    c = load_campaign(man)
    proc = root / "processed"
    o = run_paths(c, c.runs["hydrostatic_1"], str(proc))
    _ok("ingest-run", man, "hydrostatic_1", "--stream", "mocap", "--out", o.mocap)
    _ok("filter-run", man, "hydrostatic_1", "--stream", "mocap", "--in", o.mocap,
        "--out", o.mocap_filtered)
    _ok("simulate-run", man, "hydrostatic_1", "--measured", o.mocap_filtered,
        "--out", o.sim)
    _ok("compare-run", man, "hydrostatic_1", "--sim", o.sim, "--measured",
        o.mocap_filtered, "--out", o.comparison)
    return camp, proc


def _identified(camp: Path, proc: Path, monkeypatch) -> dict[str, bytes]:
    """Every file ``reconflab identify`` writes, by path (no timings in them: two identical
    fits write the same bytes)."""
    monkeypatch.setenv("SOURCE_DATE_EPOCH", "1700000000")
    out = proc / "c" / "identify"
    shutil.rmtree(out, ignore_errors=True)
    _ok("identify", camp / "campaign.toml", "--processed", proc, "--out",
        out / "identification.json")
    return {str(p.relative_to(out)): p.read_bytes() for p in sorted(out.rglob("*"))
            if p.is_file()}


def test_the_truth_key_changes_no_byte_of_the_identification(decay, monkeypatch):
    camp, proc = decay
    man = camp / "campaign.toml"
    text = man.read_text()
    with_truth = _identified(camp, proc, monkeypatch)
    man.write_text(text.replace(TRUTH_LINE, ""))
    try:
        without = _identified(camp, proc, monkeypatch)
    finally:
        man.write_text(text)
    assert "identification.json" in with_truth
    assert sorted(with_truth) == sorted(without)
    assert [p for p in with_truth if with_truth[p] != without[p]] == []


@pytest.fixture(scope="module")
def identified(decay):
    """The decay identified (with the truth key), and its document."""
    from pipeline.core.io import read_json

    camp, proc = decay
    out = proc / "c" / "identify" / "identification.json"
    if not out.exists():
        _ok("identify", camp / "campaign.toml", "--processed", proc, "--out", out)
    return camp, proc, read_json(out)


def _page(camp: Path, proc: Path, out: Path, capsys) -> tuple[int, str]:
    capsys.readouterr()
    code = main(["report-identify", str(camp / "campaign.toml"), "--processed", str(proc),
                 "--out", str(out)])
    return code, capsys.readouterr().err


def _row(page: str, name: str) -> dict[str, str]:
    """The parameter table's cells of one parameter, by column key (numbers: data-value)."""
    import re

    table = page[page.index('data-table="identified-parameters"'):]
    table = table[:table.index("</table>")]
    keys = re.findall(r'data-key="([^"]+)"', table)
    for row in re.findall(r"<tr>(.*?)</tr>", table, re.S):
        cells = re.findall(r'<td(?: class="num" data-value="([^"]*)")?[^>]*>(.*?)</td>', row)
        if cells and cells[0][1] == name:
            return {k: v or text for k, (v, text) in zip(keys, cells, strict=True)}
    raise AssertionError(f"no row {name}")


def test_the_page_shows_the_truth_beside_the_estimate(identified, tmp_path, capsys):
    import tomllib

    camp, proc, doc = identified
    code, err = _page(camp, proc, tmp_path / "identify.html", capsys)
    assert code == 0, err
    page = (tmp_path / "identify.html").read_text()
    truth = tomllib.loads((camp / "truth.toml").read_text())
    k_p = next(p for p in doc["parameters"] if p["name"] == "sphere.linear_damping.K_p")
    # truth.toml: the vehicle file's value times the truth's factor (SNAME order: K_p 4th)
    true_k_p = k_p["nominal"] * truth["vehicles"]["sphere"]["linear_damping_factor"][3]
    row = _row(page, "sphere.linear_damping.K_p")
    assert float(row["truth"]) == pytest.approx(true_k_p, rel=1e-12)
    z = (k_p["estimate"] - true_k_p) / k_p["sd"]
    assert float(row["z"]) == pytest.approx(z, rel=1e-9)
    inside = k_p["ci95"][0] <= true_k_p <= k_p["ci95"][1]
    assert row["holds"] == ("yes" if inside else "NO")
    assert f"{int(inside)} of 1 fitted parameters with a truth inside their 95 % interval" in page
    assert str(camp / "truth.toml") in page  # the page's provenance lists what it read


def test_the_page_states_the_cost_as_the_whitened_residual_rms(identified, tmp_path, capsys):
    """n is the compared samples times the fitted channels; rms = sqrt(2 cost / n) (no
    prior rows here); it is also the per-channel rms_over_noise pooled over the samples."""
    import math

    camp, proc, doc = identified
    w = doc["whitened_residuals"]
    n = sum(r["samples"] for r in doc["residuals"])
    assert w["final"]["residuals"] == w["start"]["residuals"] == n
    assert w["final"]["priors"] == 0
    assert w["final"]["residual_rms"] == pytest.approx(math.sqrt(2 * doc["cost"] / n), rel=1e-12)
    assert w["start"]["residual_rms"] == pytest.approx(math.sqrt(2 * doc["start_cost"] / n),
                                                       rel=1e-12)
    pooled = math.sqrt(sum(r["samples"] * r["rms_over_noise"] ** 2 for r in doc["residuals"])
                       / n)
    assert w["final"]["residual_rms"] == pytest.approx(pooled, rel=1e-9)
    assert w["final"]["residual_rms"] < w["start"]["residual_rms"]
    code, err = _page(camp, proc, tmp_path / "identify.html", capsys)
    assert code == 0, err
    page = (tmp_path / "identify.html").read_text()
    assert (f"{w['start']['residual_rms']:.3g} → {w['final']['residual_rms']:.3g} "
            f"(n = {n:,} residuals") in page
    assert "Prior rows rms" not in page


def test_without_the_key_the_page_has_no_truth(identified, tmp_path, capsys):
    camp, proc, _ = identified
    man = camp / "campaign.toml"
    text = man.read_text()
    man.write_text(text.replace(TRUTH_LINE, ""))
    try:
        code, err = _page(camp, proc, tmp_path / "identify.html", capsys)
    finally:
        man.write_text(text)
    assert code == 0, err
    page = (tmp_path / "identify.html").read_text()
    assert 'data-key="truth"' not in page and "fitted parameters with a truth" not in page


@pytest.mark.parametrize(("content", "message"), [
    (None, "file not found"),
    ("[vehicles.sphere\n", "not a readable TOML file"),
    ("[vehicles.sphere]\nlinear_damping_factor = [1.0, 2.0]\n",
     "vehicles.sphere.linear_damping_factor: expected 6 numbers"),
    ("vehicles = 3\n", "vehicles: expected a table"),
])
def test_a_missing_or_malformed_truth_is_one_line_naming_file_and_key(
        identified, tmp_path, capsys, monkeypatch, content, message):
    camp, proc, _ = identified
    truth = camp / "truth.toml"
    saved = truth.read_bytes()
    if content is None:
        truth.unlink()
    else:
        truth.write_text(content)
    monkeypatch.chdir(camp.parent)
    try:
        code, err = _page(Path("c"), proc, tmp_path / "identify.html", capsys)
    finally:
        truth.write_bytes(saved)
    assert code == 2
    lines = err.splitlines()
    assert len(lines) == 1, lines
    assert lines[0].startswith(f"error: c/truth.toml: {message}"), lines[0]
    assert lines[0].endswith("(named by truth in c/campaign.toml)"), lines[0]
    assert not (tmp_path / "identify.html").exists()
