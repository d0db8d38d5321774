"""A lab's own data first: a campaign of measurement-only runs from a real recording builds
with `make campaign-NAME` into a report with no model.

The recording is the real Vicon bag of tests/data (rigid-body-motion's test data, MIT): a
TransformStamped body at 50 Hz and the camera's nav_msgs/Odometry at 200 Hz.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import pytest

PROJECT_ROOT = Path(__file__).resolve().parent.parent
BAG = PROJECT_ROOT / "tests/data/vicon_transformstamped.bag"

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(shutil.which("make") is None, reason="needs GNU make"),
    pytest.mark.skipif(not (PROJECT_ROOT / ".venv/.installed").exists(),
                       reason="needs the project's .venv (run `make setup`)"),
]

MANIFEST = """
[campaign]
description = "A real Vicon recording: tracking alone, no model yet."

[runs.vicon_tracker]
kind = "measurement"
files = ["vicon_transformstamped.bag"]
bodies = { tracker = "/vicon/t265_tracker/t265_tracker" }

[runs.camera_odometry]
kind = "measurement"
files = ["vicon_transformstamped.bag"]
bodies = { t265 = "/camera/odom/sample" }
"""


def test_measurement_campaign_from_a_real_bag(tmp_path):
    root = tmp_path / "project"
    (root / "raw/pooltest").mkdir(parents=True)
    for name in ("Makefile", "pyproject.toml", "model", "pipeline"):
        (root / name).symlink_to(PROJECT_ROOT / name)
    (root / ".venv-ready").touch()
    shutil.copy(BAG, root / "raw/pooltest")
    (root / "raw/pooltest/campaign.toml").write_text(MANIFEST)
    env = {k: v for k, v in os.environ.items() if not k.startswith("MAKE")}
    r = subprocess.run(["make", "-C", str(root), "--no-print-directory",
                        f"VENV={PROJECT_ROOT / '.venv'}", f"VENV_STAMP={root / '.venv-ready'}",
                        "campaign-pooltest"], capture_output=True, text=True, env=env,
                       timeout=900)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    assert r.stdout.splitlines()[-1] == "report: reports/pooltest/index.html"
    processed = root / "processed/pooltest"
    assert not list(processed.rglob("sim.parquet"))  # nothing was simulated
    q = json.loads((processed / "vicon_tracker/quality.json").read_text())["bodies"]["tracker"]
    assert q["valid"] == 57 and q["rate_hz"] == pytest.approx(50.0, rel=1e-2)
    odo = json.loads((processed / "camera_odometry/quality.json").read_text())
    assert odo["bodies"]["t265"]["rate_hz"] == pytest.approx(200.0, rel=1e-2)
    index = (root / "reports/pooltest/index.html").read_text()
    assert "Tracking data quality" in index
    for absent in ("Simulation against experiment", "Primary MSE", "Parameters used",
                   "Joint loads"):
        assert absent not in index  # no invented model, no empty model sections
    page = (root / "reports/pooltest/runs/vicon_tracker.html").read_text()
    assert "fig-trajectory-tracker" in page and "vicon_tracker-tracker-trajectory.csv" in page
