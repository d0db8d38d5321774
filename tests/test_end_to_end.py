"""`make` over the demo campaign, as a user runs it: generate, process, report, rebuild one run.

Runs the real Makefile and CLI in a scratch project that links this tree's sources and
virtual environment, so raw/, processed/ and reports/ are the scratch project's own.
"""

from __future__ import annotations

import hashlib
import json
import os
import shlex
import shutil
import subprocess
from pathlib import Path

import pytest

PROJECT_ROOT = Path(__file__).resolve().parent.parent

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(shutil.which("make") is None, reason="needs GNU make"),
    pytest.mark.skipif(not (PROJECT_ROOT / ".venv/.installed").exists(),
                       reason="needs the project's .venv (run `make setup`)"),
]


def make(project: Path, *args: str) -> subprocess.CompletedProcess:
    """Run make in the scratch project with this tree's venv (never reinstalled here)."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("MAKE")}
    venv = [f"VENV={PROJECT_ROOT / '.venv'}", f"VENV_STAMP={project / '.venv-ready'}"]
    return subprocess.run(["make", "-C", str(project), "--no-print-directory", *venv, *args],
                          capture_output=True, text=True, env=env, timeout=1800)


def raw_hashes(project: Path) -> dict[str, str]:
    return {str(p.relative_to(project)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted((project / "raw").rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def project(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("project")
    for name in ("Makefile", "pyproject.toml", "model", "pipeline"):
        (root / name).symlink_to(PROJECT_ROOT / name)
    (root / "raw").mkdir()
    (root / ".venv-ready").touch()  # newer than pyproject.toml: make will not reinstall
    r = make(root, "-j2")
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    root.joinpath("first_build.log").write_text(r.stdout)
    return root


def test_make_builds_the_demo_report_and_says_where(project):
    out = (project / "first_build.log").read_text()
    assert "report: reports/demo/index.html" in out.splitlines()[-1]
    index = (project / "reports/demo/index.html").read_text()
    assert "hydrostatic_1" in index and "thrust_standard" in index
    summary = json.loads((project / "processed/demo/summary.json").read_text())
    mse = summary["mse_table"]["runs"]
    assert len(mse) == 5 and all(0 < v < 0.05 for v in mse.values())
    for run in ("hydrostatic_1", "hydrodynamic_identical", "hydrodynamic_small"):
        comp = json.loads((project / f"processed/demo/{run}/comparison.json").read_text())
        assert comp["run"] == run and comp["channels"]
        assert (project / f"reports/demo/runs/{run}.html").exists()
    assert (project / "reports/demo/paper/MANIFEST.json").exists()


def nothing_to_do(project: Path) -> bool:
    """A second `make` runs no command: it only prints where the report is."""
    r = make(project)
    return r.returncode == 0 and r.stdout.splitlines() == ["report: reports/demo/index.html"]


def test_second_make_has_nothing_to_do(project):
    assert nothing_to_do(project)


def test_identification_predicts_the_held_out_decays_and_finds_the_truths_roll_damping(project):
    """On the demo (its truth has the unmodelled rod): the validation runs' primary MSE
    drops at least 5x, and the pair's roll damping moves toward truth.toml's. What a decay
    measures is the assembly's damping about its swing axis (the modules' K_p and their
    translational damping at the 0.3 m lever arm, tests/identify/assembly_damping.py); its
    equivalent linear damping at each decay's amplitude must land at least 3x closer to the
    truth's than the nominal model's, and its linear coefficient must move toward the truth's."""
    import sys

    import pandas as pd

    import model
    from pipeline.core.manifest import load_campaign

    sys.path.insert(0, str(PROJECT_ROOT / "tests" / "identify"))
    import assembly_damping as ad

    doc = json.loads((project / "processed/demo/identify/identification.json").read_text())
    for run in doc["validation_runs"]:
        before, after = doc["mse_before"][run]["primary"], doc["mse_after"][run]["primary"]
        assert before / after >= 5.0, (run, before, after)
    campaign = load_campaign(project / "raw/demo/campaign.toml")
    truth_toml = project / "raw/demo/truth.toml"
    for run in (*doc["training_runs"], *doc["validation_runs"]):
        if campaign.runs[run].kind != "hydrostatic":
            continue
        nominal = model.load_scenario(campaign.runs[run].scenario)
        at = (-45.0, 0.0, 0.0)  # A's equilibrium roll, where the decay settles
        c_nom = ad.roll_damping(nominal, at)
        c_id = ad.roll_damping(ad.identified_scenario(nominal, doc), at)
        c_true = ad.roll_damping(ad.truth_scenario(nominal, truth_toml), at)
        v = ad.roll_rate_amplitude(pd.read_parquet(project / f"processed/demo/{run}/sim.parquet"))
        err_nom = ad.equivalent(c_nom, v) - ad.equivalent(c_true, v)
        err_id = ad.equivalent(c_id, v) - ad.equivalent(c_true, v)
        assert abs(err_id) < abs(err_nom) / 3, (run, err_nom, err_id)
        assert abs(c_id[0] - c_true[0]) < abs(c_nom[0] - c_true[0]), (run, c_nom, c_id, c_true)
        # per coefficient: the one the fit frees lands on the value that gives the nominal
        # model the truth's assembly damping at this decay's amplitude (not on its own truth
        # factor, which leaves out the lever-arm damping it absorbs)
        name = "sphere.linear_damping.K_p"
        k_id = next(p["estimate"] for p in doc["parameters"] if p["name"] == name)
        k_match = ad.matching_value(nominal, ad.equivalent(c_true, v), name, v, at)
        assert abs(k_id - k_match) < 0.2 * abs(0.048 - k_match), (run, k_id, k_match)


def _planned(project: Path) -> set[str]:
    """The stage commands `make -n` would run, as "command run" ("command " campaign-wide)."""
    dry = make(project, "-n")
    assert dry.returncode == 0, dry.stderr
    runs = set()
    for line in dry.stdout.splitlines():
        words = shlex.split(line)
        if words and words[0].endswith("/reconflab"):
            runs.add(f"{words[1]} {words[3] if words[1].endswith('-run') else ''}")
    return runs


def test_touching_one_raw_file_rebuilds_nothing_and_changing_it_only_that_run(project):
    """Rebuilds go by content: a touched but unchanged bag rebuilds nothing; new bytes
    rebuild exactly what reads it (shown by `make -n`, which writes nothing)."""
    before = raw_hashes(project)
    bag = project / "raw/demo/hydrostatic_3.bag"
    original = bag.read_bytes()
    os.utime(bag)  # now: newer than every output, the same bytes
    assert _planned(project) == set()
    assert nothing_to_do(project)
    try:
        bag.write_bytes((project / "raw/demo/hydrostatic_4.bag").read_bytes())
        assert _planned(project) == {
            "ingest-run hydrostatic_3", "filter-run hydrostatic_3",
            "quality-run hydrostatic_3", "simulate-run hydrostatic_3",
            "compare-run hydrostatic_3", "report-run hydrostatic_3", "summarize ",
            "report-campaign ", "report-paper ",
            # the sweep reads every comparison (it reuses its finished chunks when they match)
            "uncertainty ", "report-uncertainty ",
            "identify ", "report-identify ",  # the identification reads every comparison
            # every compared run's page draws its band of the sweep and its identified run
            *(f"report-run {r}" for r in (*(f"hydrostatic_{i}" for i in range(1, 6)),
                                          "hydrodynamic_identical", "hydrodynamic_small")),
        }
    finally:
        bag.write_bytes(original)  # the test's own edit undone (new mtime, the same bytes)
    assert nothing_to_do(project)
    assert raw_hashes(project) == before  # raw/ is never written to by the pipeline


def test_editing_one_runs_note_rebuilds_only_its_page(project):
    """The rules depend on each run's own manifest values, not on the manifest's mtime."""
    manifest = project / "raw/demo/campaign.toml"
    text = manifest.read_text()
    old = 'notes = "free decay 2 of 5'
    assert old in text
    stat = manifest.stat()
    manifest.write_text(text.replace(old, 'notes = "free decay two of 5'))
    os.utime(manifest, ns=(stat.st_atime_ns, stat.st_mtime_ns))  # as cp -p would leave it
    r = make(project)
    assert r.returncode == 0, r.stderr[-3000:]
    ran = {line.split()[1] + (" " + line.split()[3].strip("'") if "-run" in line else "")
           for line in r.stdout.splitlines() if line.split()[0].endswith("/reconflab")}
    assert ran == {"rules", "report-run hydrostatic_2", "summarize", "report-campaign",
                   "report-paper"}
    assert "free decay two of 5" in (project / "reports/demo/runs/hydrostatic_2.html").read_text()
    assert nothing_to_do(project)


def test_make_clean_keeps_raw(project):
    before = raw_hashes(project)
    assert make(project, "clean").returncode == 0
    assert not (project / "processed").exists() and not (project / "reports").exists()
    assert raw_hashes(project) == before
