"""Status records: a run that fails is listed with its stage and error, the rest builds.

Unit tests of pipeline.core.status, the CLI's records (ok, failed with the stale output
removed, skipped when an input failed), and `make` on a small generated campaign with a
measurement-only run and a run whose bag is corrupt (real broken file: a truncated copy).
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
from pathlib import Path

import pytest

from pipeline.cli import main
from pipeline.core.status import (
    StageStatus,
    failed_input,
    read_status,
    run_failure,
    status_path,
    write_status,
)

PROJECT_ROOT = Path(__file__).resolve().parent.parent


def test_records_round_trip_and_live_beside_the_output(tmp_path):
    out = tmp_path / "run" / "sim.parquet"
    st = StageStatus("simulate", str(out), "failed", "x.parquet: no motion found")
    write_status(st)
    assert status_path(out) == tmp_path / "run" / ".status" / "sim.parquet.json"
    assert read_status(out) == st
    assert read_status(tmp_path / "other.parquet") is None
    status_path(out).write_text("{not json")
    assert read_status(out) is None


def test_run_failure_names_the_first_failed_stage_not_the_skipped_ones(tmp_path):
    a, b, c = (str(tmp_path / n) for n in ("mocap.parquet", "sim.parquet", "comparison.json"))
    write_status(StageStatus("ingest", a, "ok"))
    write_status(StageStatus("simulate", b, "failed", "boom"))
    write_status(StageStatus("compare", c, "skipped", "not built", b))
    assert run_failure([a, b, c]).stage == "simulate"
    write_status(StageStatus("simulate", b, "ok"))
    assert run_failure([a, b, c]).outcome == "skipped"  # its cause lies outside the list
    write_status(StageStatus("compare", c, "ok"))
    assert run_failure([a, b, c]) is None
    assert failed_input([a]) is None  # missing but its record says ok: not a failure


def _tiny_campaign(root: Path) -> Path:
    """A measurement run over a two-body CSV (the CSV reader; no model)."""
    import numpy as np

    t = np.arange(0, 20, 0.01)
    lines = ["time,rov.x,rov.y,rov.z,rov.qw,rov.qx,rov.qy,rov.qz"]
    rng = np.random.default_rng(3)
    for ti in t:
        x, y, z = 0.1 * np.sin(0.5 * ti) + rng.normal(0, 1e-4, 3)
        lines.append(f"{ti:.3f},{x:.6f},{y:.6f},{z:.6f},1,0,0,0")
    (root / "pose.csv").write_text("\n".join(lines) + "\n")
    (root / "campaign.toml").write_text(
        '[runs.still]\nkind = "measurement"\nfiles = ["pose.csv"]\nbodies = { A = "rov" }\n'
        '[runs.still.csv]\ntime_column = "time"\n')
    return root / "campaign.toml"


def test_cli_records_failure_removes_stale_output_and_skips_downstream(tmp_path):
    manifest = _tiny_campaign(tmp_path)
    mocap = tmp_path / "p" / "mocap.parquet"
    filt = tmp_path / "p" / "mocap_filtered.parquet"
    assert main(["ingest-run", str(manifest), "still", "--stream", "mocap",
                 "--out", str(mocap)]) == 0
    assert read_status(mocap).ok
    assert main(["filter-run", str(manifest), "still", "--stream", "mocap",
                 "--in", str(mocap), "--out", str(filt)]) == 0
    assert filt.exists() and read_status(filt).ok
    # the raw file goes bad: ingest fails, its stale output and sidecar go
    (tmp_path / "pose.csv").write_text("time,x\n")
    assert main(["ingest-run", str(manifest), "still", "--stream", "mocap",
                 "--out", str(mocap)]) == 2
    st = read_status(mocap)
    assert st.outcome == "failed" and "pose.csv" in st.error
    assert not mocap.exists() and not Path(str(mocap) + ".provenance.json").exists()
    # the filter is skipped, naming the input that failed; its stale output goes too
    assert main(["filter-run", str(manifest), "still", "--stream", "mocap",
                 "--in", str(mocap), "--out", str(filt)]) == 2
    st = read_status(filt)
    assert st.outcome == "skipped" and st.cause == str(mocap) and not filt.exists()
    assert run_failure([str(mocap), str(filt)]).stage == "ingest"


def test_a_failing_command_never_removes_its_input(tmp_path):
    manifest = _tiny_campaign(tmp_path)
    mocap = tmp_path / "mocap.parquet"
    assert main(["ingest-run", str(manifest), "still", "--stream", "mocap",
                 "--out", str(mocap)]) == 0
    before = mocap.read_bytes()
    assert main(["filter-run", str(manifest), "still", "--stream", "mocap",
                 "--in", str(mocap), "--out", str(mocap)]) == 2
    assert mocap.read_bytes() == before


def test_a_missing_file_of_another_run_is_not_this_runs_error(tmp_path):
    manifest = _tiny_campaign(tmp_path)
    manifest.write_text(manifest.read_text() + '[runs.gone]\nkind = "measurement"\n'
                        'files = ["nowhere.csv"]\nbodies = { A = "rov" }\n')
    out = tmp_path / "mocap.parquet"
    assert main(["ingest-run", str(manifest), "still", "--stream", "mocap",
                 "--out", str(out)]) == 0
    assert main(["ingest-run", str(manifest), "gone", "--stream", "mocap",
                 "--out", str(tmp_path / "g.parquet")]) == 2
    assert "runs.gone.files" in read_status(tmp_path / "g.parquet").error


# --- make on a generated campaign ---------------------------------------------------------

def _make(project: Path, *args: str) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if not k.startswith("MAKE")}
    venv = [f"VENV={PROJECT_ROOT / '.venv'}", f"VENV_STAMP={project / '.venv-ready'}"]
    return subprocess.run(["make", "-C", str(project), "--no-print-directory", *venv, *args],
                          capture_output=True, text=True, env=env, timeout=1800)


def _hashes(folder: Path) -> dict[str, str]:
    return {str(p): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("make") is None, reason="needs GNU make")
@pytest.mark.skipif(not (PROJECT_ROOT / ".venv/.installed").exists(),
                    reason="needs the project's .venv (run `make setup`)")
def test_make_reports_what_it_can_and_fails_at_the_end(tmp_path):
    root = tmp_path / "project"
    root.mkdir()
    for name in ("Makefile", "pyproject.toml", "model", "pipeline"):
        (root / name).symlink_to(PROJECT_ROOT / name)
    (root / ".venv-ready").touch()
    raw = root / "raw" / "mini"
    subprocess.run([str(PROJECT_ROOT / ".venv/bin/reconflab"), "synth", str(raw), "--small"],
                   check=True, capture_output=True)
    data = (raw / "hydrostatic_2.bag").read_bytes()
    (raw / "broken.bag").write_bytes(data[: len(data) // 3])  # a truncated copy
    # the free decays only (the small campaign's load-cell plateaus are too short to fit)
    text = (raw / "campaign.toml").read_text().split("\n[runs.hydrodynamic_identical]")[0]
    text += ('\n[runs.just_tracking]\nkind = "measurement"\nfiles = ["hydrostatic_1.bag"]\n'
             'bodies = { A = "/qualisys/A/pose", B = "/qualisys/B/pose" }\n'
             '\n[runs.cut_short]\nkind = "hydrostatic"\nfiles = ["broken.bag"]\n'
             'scenario = "scenarios/hydrostatic.toml"\n'
             'bodies = { A = "/qualisys/A/pose", B = "/qualisys/B/pose" }\n')
    # a small sweep: it goes on without the failed run (and the measurement run)
    sweep = ('\n[uncertainty]\nsamples = 2\nseed = 1\n[uncertainty.parameters]\n'
             '"sphere.r_b.z" = { dist = "normal", sd = 0.001 }\n')
    (raw / "campaign.toml").write_text(text + sweep)
    before = _hashes(root / "raw")
    r = _make(root, "-j2")
    assert r.returncode == 2, r.stdout[-2000:] + r.stderr[-2000:]
    assert "failed: mini/cut_short (ingest):" in r.stderr and "broken.bag" in r.stderr
    assert _hashes(root / "raw") == before
    processed = root / "processed" / "mini"
    assert not (processed / "cut_short" / "mocap.parquet").exists()
    assert (processed / "hydrostatic_1" / "comparison.json").exists()
    summary = json.loads((processed / "summary.json").read_text())
    assert summary["runs"]["cut_short"]["failed"]["stage"] == "ingest"
    assert "hydrostatic_2" in summary["mse_table"]["runs"]
    index = (root / "reports" / "mini" / "index.html").read_text()
    assert "Runs that failed" in index and "broken.bag" in index
    assert "Tracking data quality" in index
    page = (root / "reports" / "mini" / "runs" / "cut_short.html").read_text()
    assert "Build failed" in page and "ingest stage" in page
    sweep_doc = json.loads((processed / "uncertainty" / "uncertainty.json").read_text())
    assert sorted(sweep_doc["runs"]) == ["hydrostatic_1", "hydrostatic_2"]
    quality = (root / "reports" / "mini" / "runs" / "just_tracking.html").read_text()
    assert "Data quality per body" in quality and "fig-trajectory-A" in quality
    assert "MSE" not in quality.split("Data quality", 1)[1].split("Provenance")[0]
    # the broken run is taken out: the next make builds, and exits 0
    (raw / "campaign.toml").write_text(text.split("\n[runs.cut_short]")[0] + "\n" + sweep)
    r = _make(root, "-j2")
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    index = (root / "reports" / "mini" / "index.html").read_text()
    assert "Runs that failed" not in index


def test_a_failed_campaign_stage_is_recorded_and_listed(tmp_path, capsys):
    manifest = _tiny_campaign(tmp_path)  # no motion run: nothing to identify
    out = tmp_path / "p" / "c" / "identify" / "identification.json"
    assert main(["identify", str(manifest), "--processed", str(tmp_path / "p"),
                 "--out", str(out)]) == 2
    st = read_status(out)
    assert st.outcome == "failed" and st.stage == "identify" and not out.exists()
    capsys.readouterr()
    (tmp_path / "p" / tmp_path.name).mkdir(parents=True, exist_ok=True)
    target = tmp_path / "p" / tmp_path.name / "identify" / "identification.json"
    write_status(StageStatus("identify", str(target), "failed", st.error))
    assert main(["status", str(manifest), "--processed", str(tmp_path / "p")]) == 2
    assert f"failed: {tmp_path.name} (identify): " in capsys.readouterr().err
