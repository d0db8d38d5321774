"""A thrust stand alone: a campaign of one load-cell run naming no vehicle builds with
``make campaign-NAME`` (RAW, PROCESSED and REPORTS outside the tree) into its fit, run page,
campaign page and paper exports, labelled by run, with no vehicle invented.

The log is tests/data/crazyflie_loadcell/ (a seeded fixture in the format bitcraze's
system-id scripts write; see its README): grams, 16-bit motor commands, no time column.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

PROJECT_ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(PROJECT_ROOT / "tests" / "thrust"))
from crazyflie_data import FILE, K_Q  # noqa: E402

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(shutil.which("make") is None, reason="needs GNU make"),
    pytest.mark.skipif(not (PROJECT_ROOT / ".venv/.installed").exists(),
                       reason="needs the project's .venv (run `make setup`)"),
]

MANIFEST = """
[campaign]
description = "A Crazyflie motor on a thrust stand, nothing else"

[loadcell]
cells = ["weight[g]"]
time_column = false
sample_rate_hz = 10.0
command_unit = "counts"
command_full_scale = 65535

[runs.cf21]
kind = "thrust"
files = ["data_static_crazyflie.csv"]
"""


def test_a_thrust_only_campaign_builds_without_a_vehicle(tmp_path):
    raw, processed, reports = tmp_path / "raw", tmp_path / "processed", tmp_path / "reports"
    (raw / "stand").mkdir(parents=True)
    shutil.copy(FILE, raw / "stand")
    (raw / "stand/campaign.toml").write_text(MANIFEST)
    (tmp_path / ".venv-ready").touch()
    env = {k: v for k, v in os.environ.items() if not k.startswith("MAKE")}
    r = subprocess.run(["make", "-C", str(PROJECT_ROOT), "--no-print-directory",
                        f"VENV_STAMP={tmp_path / '.venv-ready'}", f"RAW={raw}",
                        f"PROCESSED={processed}", f"REPORTS={reports}", "campaign-stand"],
                       capture_output=True, text=True, env=env, timeout=900)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    assert r.stdout.splitlines()[-1] == f"report: {reports}/stand/index.html"
    assert "not used" not in r.stdout + r.stderr
    fit = json.loads((processed / "stand/cf21/thrust_fit.json").read_text())
    assert fit["vehicle"] is None
    assert abs(fit["K_Q"] - K_Q) < 3 * fit["K_Q_se"]  # the fixture's curve, 16-bit counts
    summary = json.loads((processed / "stand/summary.json").read_text())
    assert summary["runs"]["cf21"]["vehicle"] is None
    assert summary["thrust_fits"]["cf21"]["K_Q"] == fit["K_Q"]
    index = (reports / "stand/index.html").read_text()
    assert "Thrust fits per run (cf. Table IV)" in index
    assert "Thrust characteristic per run" in index
    for absent in ("Vehicle", "vehicle", "not used", "Primary MSE", "Parameters used"):
        assert absent not in index.split("Provenance")[0], absent  # nothing invented
    assert (reports / "stand/runs/cf21.html").exists()
    paper = reports / "stand/paper"
    listed = {e["name"] for e in json.loads((paper / "MANIFEST.json").read_text())["files"]}
    assert {"table_thrust.tex", "table_thrust_full.tex", "table_thrust.csv",
            "fig_thrust.pdf"} <= listed
    assert "\ncf21 & " in (paper / "table_thrust.tex").read_text()
    full = (paper / "table_thrust_full.tex").read_text()
    assert "Thrust fits per run" in full and "cf21 & cf21" not in full
    assert not (PROJECT_ROOT / "raw/stand").exists()  # the tree's raw/ untouched
