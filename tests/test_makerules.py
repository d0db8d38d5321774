"""Generated make rules: touching one raw file rebuilds exactly its run (pipeline.rules.makerules)."""

from __future__ import annotations

import os
import shutil
import subprocess
import textwrap
import time
from pathlib import Path

import pytest

from pipeline.core.manifest import load_campaign
from pipeline.rules.makerules import render_rules, stage_sources

pytestmark = pytest.mark.skipif(shutil.which("make") is None, reason="needs GNU make")

MANIFEST = """
[vehicles.standard]
params = "standard.toml"

[runs.hs1]
kind = "hydrostatic"
files = ["hs1.bag"]
scenario = "hs.toml"
bodies = { A = "/A/pose", B = "/B/pose" }

[runs.hs2]
kind = "hydrostatic"
files = ["hs2.bag"]
scenario = "hs.toml"
bodies = { A = "/A/pose", B = "/B/pose" }

[runs.hd1]
kind = "hydrodynamic"
files = ["hd1.mcap"]
scenario = "hd.toml"
bodies = { A = "/A/pose", B = "/B/pose" }
pwm_topic = "/pwm"
pwm_channels = ["A.T1", "B.T1"]
thrust_fits = { "A.T1" = "th1", "B.T1" = "th1" }

[runs.th1]
kind = "thrust"
vehicle = "standard"
files = ["th1.csv"]

[runs."odd name: <b>"]
kind = "thrust"
vehicle = "standard"
files = ["th2.csv"]
"""

# A stand-in for the CLI: logs its subcommand and run, then writes the --out file.
FAKE = """#!/usr/bin/env bash
cmd=$1; run=${3:-}; out=""; case "$run" in --*) run="";; esac
while [ $# -gt 0 ]; do [ "$1" = --out ] && out=$2; shift; done
echo "$cmd $run" >> "$(dirname "$0")/calls.log"
mkdir -p "$(dirname "$out")" && echo done > "$out"
"""

DRIVER = """
RECONFLAB := ./fake
VENV_STAMP := stamp
all:
stamp: ; touch $@
include processed/rules.mk
all: $(CAMPAIGN_TARGETS)
"""


@pytest.fixture
def project(tmp_path: Path) -> Path:
    camp = tmp_path / "raw" / "c1"
    camp.mkdir(parents=True)
    for f in ("standard.toml", "hs1.bag", "hs2.bag", "hd1.mcap", "hs.toml", "hd.toml",
              "th1.csv", "th2.csv"):
        (camp / f).write_text(f)
    (camp / "campaign.toml").write_text(textwrap.dedent(MANIFEST))
    (tmp_path / "fake").write_text(FAKE)
    (tmp_path / "fake").chmod(0o755)
    (tmp_path / "Makefile").write_text(DRIVER.replace("\n    ", "\n\t"))
    rules = render_rules([load_campaign(camp)], tmp_path)
    (tmp_path / "processed").mkdir()
    (tmp_path / "processed" / "rules.mk").write_text(rules)
    return tmp_path


def make(project: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run(["make", "-C", str(project), *args], capture_output=True, text=True)


def calls(project: Path) -> list[str]:
    log = project / "calls.log"
    lines = log.read_text().splitlines() if log.exists() else []
    log.unlink(missing_ok=True)
    return sorted(lines)


def test_full_build_then_nothing_to_do(project):
    r = make(project, "-j2")
    assert r.returncode == 0, r.stderr
    done = calls(project)
    assert "simulate-run hd1" in done and "thrust-run th1" in done
    assert "ingest-run hd1" in done and done.count("ingest-run hd1") == 2  # mocap + pwm
    assert done.count("report-run hs1") == 1
    assert {"summarize ", "report-campaign ", "report-paper "} <= set(done)
    assert make(project, "-q").returncode == 0  # up to date: nothing to rebuild


def test_touching_one_raw_file_rebuilds_exactly_its_run(project):
    assert make(project, "-j2").returncode == 0
    calls(project)
    time.sleep(0.01)
    future = time.time() + 5
    os.utime(project / "raw/c1/hs2.bag", (future, future))
    r = make(project)
    assert r.returncode == 0, r.stderr
    assert calls(project) == sorted([
        "ingest-run hs2", "filter-run hs2", "simulate-run hs2", "compare-run hs2",
        "report-run hs2", "summarize ", "report-campaign ", "report-paper ",
    ])


def test_thrust_log_rebuilds_the_fit_and_the_runs_that_use_it(project):
    assert make(project).returncode == 0
    calls(project)
    future = time.time() + 5
    os.utime(project / "raw/c1/th1.csv", (future, future))
    assert make(project).returncode == 0
    got = calls(project)
    assert "thrust-run th1" in got and "simulate-run hd1" in got
    assert not any(c.endswith(("hs1", "hs2")) for c in got)


def test_odd_run_names_get_safe_targets(project):
    assert make(project).returncode == 0
    pages = sorted(p.name for p in (project / "reports/c1/runs").iterdir())
    assert len(pages) == 5
    assert all(":" not in p and "<" not in p for p in pages)


def test_stage_sources_are_the_real_files(project_root):
    ingest = stage_sources("ingest", project_root)
    assert "pipeline/core/manifest.py" in ingest and "pipeline/core/io.py" in ingest
    assert "pipeline/ingest/bags.py" in ingest
    for later in ("filter", "thrust", "simulate", "compare", "summary", "report"):
        # editing the bag decoder re-ingests, and nothing else
        assert "pipeline/ingest/bag_decode.py" not in stage_sources(later, project_root), later
    assert all((project_root / f).is_file() for f in ingest)
    assert "model/kernels.py" not in ingest and "model/simulation.py" not in ingest  # no physics
    assert "model/kernels.py" in stage_sources("simulate", project_root)
    report = stage_sources("report", project_root)
    assert "pipeline/thrust/figure.py" in report  # drawn by the thrust stage's figure code
    assert any(f.startswith("pipeline/report/templates/") for f in report)


def test_stage_sources_follow_imports_inside_functions(tmp_path):
    from pipeline.rules.makerules import STAGE_COMMANDS

    body = {"ingest": "def run():\n    import pipeline.b.c\n",
            "filter": "from pipeline.b import L\n"}
    for stage, command in STAGE_COMMANDS.items():
        f = tmp_path / command
        f.parent.mkdir(parents=True, exist_ok=True)
        f.write_text(body.get(stage, ""))
    files = {
        "pipeline/__init__.py": "",
        "pipeline/b/__init__.py": ("from typing import TYPE_CHECKING\nfrom . import d\n"
                                   "if TYPE_CHECKING:\n    from pipeline.b.lazy import L\n"),
        "pipeline/b/c.py": "import model.x\n",
        "pipeline/b/d.py": "",
        "pipeline/b/lazy.py": "",
        "pipeline/b/unused.py": "",
        "model/x.py": "",
    }
    for name, text in files.items():
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).write_text(text)
    common = ["pipeline/__init__.py", "pipeline/b/__init__.py", "pipeline/b/d.py"]
    # importing a submodule runs the package but does not load its lazy exports
    assert stage_sources("ingest", tmp_path) == sorted(
        [*common, "pipeline/b/c.py", "model/x.py", "pipeline/commands/ingest.py"])
    # using the package's names does
    assert stage_sources("filter", tmp_path) == sorted(
        [*common, "pipeline/b/lazy.py", "pipeline/commands/filter.py"])
