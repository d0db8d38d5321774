"""The Makefile and the generated rules (pipeline.rules.makerules), run by real make in a
scratch project with a stand-in CLI: each change rebuilds exactly what depends on it,
whatever the mtimes, a touched but unchanged file rebuilds nothing, and nothing is skipped
silently."""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from model.scenario_files import scenario_files
from pipeline.rules.makerules import render_rules, stage_sources

pytestmark = pytest.mark.skipif(shutil.which("make") is None, reason="needs GNU make")

PROJECT_ROOT = Path(__file__).resolve().parent.parent

MANIFEST = """
[vehicles.standard]
params = "standard.toml"

[identify]                      # the identification (defaults: the last run of each kind holds out)

[runs.hs1]
kind = "hydrostatic"
files = ["hs1.bag"]
scenario = "hs.toml"
bodies = { A = "/A/pose", B = "/B/pose" }
notes = "first"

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

FILES = {
    "hs.toml": '[modules.A]\nparams = "sphere.toml"\n[modules.B]\nparams = "sphere.toml"\n',
    "hd.toml": '[modules.A]\nparams = "standard.toml"\n[modules.B]\nparams = "standard.toml"\n',
    "sphere.toml": "mass = 14.0\n",
    "standard.toml": 'mass = 14.3\n[[thrusters]]\nname = "T1"\nfit = "fits/t200.json"\n',
    "fits/t200.json": "{}\n",
    "hs1.bag": "", "hs2.bag": "", "hd1.mcap": "", "th1.csv": "", "th2.csv": "",
}

DEMO = """
[runs.thrust_demo]
kind = "thrust"
vehicle = "v"
files = ["t.csv"]
[vehicles.v]
params = "v.toml"
"""

# A stand-in for the CLI: `rules` and `status` are the real ones; `synth` copies a tiny
# campaign; every other subcommand logs "CAMPAIGN COMMAND RUN" and writes its --out file. A
# run stage of RUN fails (status record "failed", exit 2, no output) while fail-RUN exists,
# as the real stage does on a missing raw or parameter file; else it records "ok".
FAKE = f"""#!/usr/bin/env bash
here=$(dirname "$0")
case "$1" in
  rules|status) echo $1 >> "$here/calls.log"; exec {sys.executable} -m pipeline.cli "$@";;
  synth) echo synth >> "$here/calls.log"; cp -r "$here/demo-template" "$2"; exit 0;;
esac
cmd=$1; camp=$(basename "$(dirname "$2")"); run=${{3:-}}; out=""
case "$run" in --*) run="";; esac
while [ $# -gt 0 ]; do [ "$1" = --out ] && out=$2; shift; done
echo "$camp $cmd $run" >> "$here/calls.log"
mkdir -p "$(dirname "$out")"
case "$cmd" in
  ingest-run|filter-run|quality-run|thrust-run|simulate-run|compare-run)
    st="$(dirname "$out")/.status"; mkdir -p "$st"
    rec="$st/$(basename "$out").json"
    if [ -e "$here/fail-$run" ]; then
      printf '{{"stage": "%s", "output": "%s", "outcome": "failed", "error": "%s"}}' \
        "$cmd" "$out" "$run: $(cat "$here/fail-$run")" > "$rec"
      rm -f "$out"; echo "error: $run: $(cat "$here/fail-$run")" >&2; exit 2
    fi
    printf '{{"stage": "%s", "output": "%s", "outcome": "ok"}}' "$cmd" "$out" > "$rec";;
esac
echo done > "$out"
"""


def write_campaign(folder: Path, manifest: str = MANIFEST) -> None:
    for name, text in FILES.items():
        (folder / name).parent.mkdir(parents=True, exist_ok=True)
        (folder / name).write_text(text)
    (folder / "campaign.toml").write_text(textwrap.dedent(manifest))


def scratch(root: Path) -> Path:
    root.mkdir(parents=True, exist_ok=True)
    for name in ("Makefile", "pyproject.toml", "pipeline", "model"):
        (root / name).symlink_to(PROJECT_ROOT / name)
    (root / ".venv-ready").touch()  # newer than pyproject.toml: make will not reinstall
    (root / "fake").write_text(FAKE)
    (root / "fake").chmod(0o755)
    demo = root / "demo-template"
    demo.mkdir()
    (demo / "campaign.toml").write_text(DEMO)
    (demo / "t.csv").write_text("")
    (demo / "v.toml").write_text("mass = 1.0\n")
    (root / "raw").mkdir()
    return root


@pytest.fixture
def project(tmp_path: Path) -> Path:
    root = scratch(tmp_path)
    (root / "raw/c1").mkdir()
    write_campaign(root / "raw/c1")
    return root


def make(project: Path, *args: str) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if not k.startswith("MAKE")}
    return subprocess.run(
        ["make", "-C", str(project), "--no-print-directory", f"RECONFLAB={project}/fake",
         f"VENV_STAMP={project}/.venv-ready", *args],
        capture_output=True, text=True, env=env, timeout=600)


def calls(project: Path, rules: bool = False) -> list[str]:
    """The logged CLI calls since the last look (without `rules` unless asked)."""
    log = project / "calls.log"
    lines = log.read_text().splitlines() if log.exists() else []
    log.unlink(missing_ok=True)
    return sorted(c.strip() for c in lines if rules or c != "rules")


def built(project: Path, *args: str) -> None:
    r = make(project, *args)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]


def touch_later(path: Path) -> None:
    """Make ``path`` newer than everything built so far."""
    future = time.time() + 5
    os.utime(path, (future, future))


def change_later(path: Path) -> None:
    """Change ``path``'s content (one more line) and make it newer than everything built."""
    with open(path, "a") as fh:
        fh.write("\n")
    touch_later(path)


def edit(path: Path, old: str, new: str, *, old_mtime: bool = True) -> None:
    """Change a file's text, optionally keeping an old mtime (as tar or cp -p would)."""
    text = path.read_text()
    assert old in text
    path.write_text(text.replace(old, new))
    if old_mtime:
        os.utime(path, (1e9, 1e9))


CAMPAIGN_PAGES = ["c1 report-campaign", "c1 report-paper", "c1 summarize"]
#: the identification and its page: rebuilt when a run's simulation or comparison is
# the identification, and the motion runs' pages: each draws its identified simulation
IDENTIFY = ["c1 identify", "c1 report-identify", "c1 report-run hd1", "c1 report-run hs1",
            "c1 report-run hs2"]


def expected(*commands: str) -> list[str]:
    """The commands a build should run, once each, sorted as calls() gives them."""
    return sorted(set(commands))


def test_full_build_then_nothing_to_do(project):
    built(project, "-j2")
    done = calls(project, rules=True)
    assert done.count("rules") == 1
    assert "c1 simulate-run hd1" in done and "c1 thrust-run th1" in done
    assert done.count("c1 ingest-run hd1") == 2  # mocap + pwm
    assert done.count("c1 report-run hs1") == 1
    assert set(CAMPAIGN_PAGES) <= set(done) and set(IDENTIFY) <= set(done)
    r = make(project)
    assert r.returncode == 0 and r.stdout.splitlines() == ["report: reports/c1/index.html"]
    assert calls(project, rules=True) == []  # no command, not even the generator


def test_changing_one_raw_file_rebuilds_exactly_its_run(project):
    built(project, "-j2")
    calls(project)
    change_later(project / "raw/c1/hs2.bag")
    built(project)
    assert calls(project) == expected(
        "c1 ingest-run hs2", "c1 filter-run hs2", "c1 quality-run hs2", "c1 simulate-run hs2",
        "c1 compare-run hs2", "c1 report-run hs2", *CAMPAIGN_PAGES, *IDENTIFY)


def outputs_state(project: Path) -> dict[str, tuple[int, str]]:
    """mtime and SHA-256 of every file make wrote (the signatures' stat memo aside: it
    records the new mtimes)."""
    return {k: v for k, v in tree(project).items()
            if k.startswith(("processed/", "reports/")) and not k.endswith("stat.json")
            and (project / k).is_file()}


def targets(project: Path) -> list[str]:
    """The campaign targets of the generated rules (pages, paper exports, identification)."""
    text = (project / "processed/rules.mk").read_text()
    return text.split("\nCAMPAIGN_TARGETS := ", 1)[1].split("\n", 1)[0].split()


def test_touching_every_raw_file_unchanged_rebuilds_nothing(project):
    built(project, "-j2")
    calls(project, rules=True)
    before = outputs_state(project)
    for p in (project / "raw").rglob("*"):  # manifest, raw logs, scenarios, modules, fits
        touch_later(p)
    r = make(project)
    assert r.returncode == 0, r.stderr
    assert r.stdout.splitlines() == ["report: reports/c1/index.html"]
    assert calls(project, rules=True) == []  # no stage, not even the rule generator
    assert outputs_state(project) == before  # no output rewritten, no mtime moved
    # make agrees that every target is up to date (`all` itself has a recipe: -q says 1)
    assert make(project, "-q", *targets(project)).returncode == 0
    dry = make(project, "-n", *targets(project))
    assert dry.returncode == 0 and "fake" not in dry.stdout, dry.stdout  # nothing it would run
    assert calls(project, rules=True) == [] and outputs_state(project) == before


def test_one_changed_byte_rebuilds_its_run_whatever_its_mtime(project):
    bag = project / "raw/c1/hs2.bag"
    bag.write_text("a")
    built(project)
    calls(project)
    bag.write_text("b")  # same size
    touch_later(bag)
    assert make(project, "-q", "reports/c1/runs/hs2.html").returncode != 0
    # hs1's own outputs are current (its page is not: it draws the identification)
    assert make(project, "-q", "processed/c1/hs1/comparison.json").returncode == 0
    assert "c1/hs2" in make(project, "-n").stdout
    built(project)
    run = ["ingest-run", "filter-run", "quality-run", "simulate-run", "compare-run",
           "report-run"]
    assert calls(project) == expected(*(f"c1 {c} hs2" for c in run), *CAMPAIGN_PAGES,
                                      *IDENTIFY)
    sig = project / "processed/.signatures/raw/c1/hs2.bag.sha256"
    assert sig.read_text() == f"{hashlib.sha256(b'b').hexdigest()}  raw/c1/hs2.bag\n"
    bag.write_text("c")
    os.utime(bag, (1e9, 1e9))  # older than every output, as cp -p or tar would leave it
    built(project)
    assert calls(project) == expected(*(f"c1 {c} hs2" for c in run), *CAMPAIGN_PAGES,
                                      *IDENTIFY)
    built(project)
    assert calls(project) == []


def test_signatures_of_an_existing_build_keep_it_up_to_date(project):
    """Outputs built before signatures existed (a tree from an older version) are not
    rebuilt: the first signatures take their files' mtimes."""
    built(project)
    calls(project)
    shutil.rmtree(project / "processed/.signatures")
    built(project)
    assert calls(project) == []


def test_thrust_log_rebuilds_the_fit_and_the_runs_that_use_it(project):
    built(project)
    calls(project)
    change_later(project / "raw/c1/th1.csv")
    built(project)
    got = calls(project)
    assert "c1 thrust-run th1" in got and "c1 simulate-run hd1" in got
    # the free decays are not redone (their pages are: they draw the new identification)
    assert [c for c in got if c.endswith(("hs1", "hs2"))] == ["c1 report-run hs1",
                                                              "c1 report-run hs2"]


def test_odd_run_names_get_safe_targets(project):
    built(project)
    pages = sorted(p.name for p in (project / "reports/c1/runs").iterdir())
    assert len(pages) == 5
    assert all(":" not in p and "<" not in p for p in pages)


def test_a_scenario_parameter_file_resimulates_the_runs_using_it(project):
    built(project)
    calls(project)
    change_later(project / "raw/c1/sphere.toml")  # named by hs.toml (hs1, hs2), not hd.toml
    built(project)
    assert calls(project) == expected(
        *(f"c1 {c}-run {r}" for c in ("simulate", "compare", "report") for r in ("hs1", "hs2")),
        *CAMPAIGN_PAGES, *IDENTIFY)
    change_later(project / "raw/c1/fits/t200.json")  # a thruster's `fit = ...` of hd1's modules
    built(project)
    assert calls(project) == expected("c1 simulate-run hd1", "c1 compare-run hd1",
                                      "c1 report-run hd1", *CAMPAIGN_PAGES, *IDENTIFY)


def test_editing_one_runs_note_rebuilds_its_page_and_the_campaign_pages(project):
    built(project)
    calls(project)
    edit(project / "raw/c1/campaign.toml", 'notes = "first"', 'notes = "first, redone"')
    built(project)
    assert calls(project) == sorted(["c1 report-run hs1", *CAMPAIGN_PAGES])


def test_editing_one_runs_cutoff_rebuilds_that_run_only(project):
    built(project)
    calls(project)
    manifest = project / "raw/c1/campaign.toml"
    manifest.write_text(manifest.read_text() + "\n[runs.hs2.filter]\nmocap_cutoff_hz = 4.0\n")
    os.utime(manifest, (1e9, 1e9))
    built(project)
    assert calls(project) == expected(
        "c1 filter-run hs2", "c1 quality-run hs2", "c1 simulate-run hs2", "c1 compare-run hs2",
        "c1 report-run hs2", *CAMPAIGN_PAGES, *IDENTIFY)
    stamp = project / "processed/c1/hs2/.settings/filter.json"
    assert '"mocap_cutoff_hz": 4.0' in stamp.read_text()
    assert '"mocap_cutoff_hz": 5.0' in (project / "processed/c1/hs1/.settings/filter.json"
                                        ).read_text()  # the campaign default it inherits


def test_a_campaign_copied_in_with_old_mtimes_is_picked_up(project):
    built(project)
    calls(project)
    c2 = project / "raw/c2"
    shutil.copytree(project / "raw/c1", c2)
    for p in [c2, *c2.rglob("*")]:
        os.utime(p, (1e9, 1e9), follow_symlinks=False)  # older than rules.mk
    built(project)
    got = calls(project)
    assert "c2 ingest-run hs1" in got and "c2 report-campaign" in got
    assert not any(c.startswith("c1 ") for c in got)
    assert (project / "reports/c2/index.html").exists()


def test_a_deleted_campaign_leaves_no_rules_behind(project):
    shutil.copytree(project / "raw/c1", project / "raw/c2")
    built(project)
    shutil.rmtree(project / "raw/c2")
    r = make(project)
    assert r.returncode == 0, r.stderr
    assert r.stdout.splitlines()[-1] == "report: reports/c1/index.html"
    assert "raw/c2" not in (project / "processed/rules.mk").read_text()


def test_a_missing_raw_file_fails_its_run_and_the_others_build(project):
    manifest = project / "raw/c1/campaign.toml"
    manifest.write_text(manifest.read_text() + textwrap.dedent("""
        [runs.gone]
        kind = "hydrostatic"
        files = ["missing.bag"]
        scenario = "hs.toml"
        bodies = { A = "/A/pose", B = "/B/pose" }
        """))
    said = "raw/c1/missing.bag: file not found (named by runs.gone.files in raw/c1/campaign.toml)"
    (project / "fail-gone").write_text(said)  # what the real ingest says
    r = make(project)
    assert r.returncode == 2  # make's last step: a run failed
    # the lines naming the file are the stages' (here every stage of the run fails on it;
    # the real ones after the ingest say "skipped"): make's rule for the file says nothing
    errors = [line for line in r.stderr.splitlines() if "missing.bag" in line
              and not line.startswith("failed: ")]
    assert errors and all(line == f"error: gone: {said}" for line in errors), r.stderr
    assert f"failed: c1/gone (ingest-run): gone: {said}" in r.stderr  # the closing list
    got = calls(project)
    for run in ("hs1", "hs2", "hd1", "gone"):
        assert f"c1 report-run {run}" in got  # the failed run's page says what failed
    assert "c1 summarize" in got and "c1 report-campaign" in got  # the rest is reported
    assert "status" in got
    assert make(project).returncode == 2  # again: never a silent success
    (project / "raw/c1/missing.bag").write_text("")  # the file arrives
    (project / "fail-gone").unlink()
    built(project)
    assert "c1 report-run gone" in calls(project)


def test_a_missing_scenario_parameter_file_names_the_scenario_key(project):
    (project / "raw/c1/sphere.toml").unlink()
    said = ("raw/c1/sphere.toml: file not found (named by modules.A.params in raw/c1/hs.toml); "
            "check the path")
    for run in ("hs1", "hs2"):  # the real simulation fails on the missing file, so
        (project / f"fail-{run}").write_text(said)
    r = make(project)
    assert r.returncode == 2
    # the stages say it (the fake's every stage of the runs); make's rule for it says nothing
    errors = [line for line in r.stderr.splitlines() if line.startswith("error:")
              and "sphere.toml" in line]
    assert errors and all(line in (f"error: hs1: {said}", f"error: hs2: {said}")
                          for line in errors), r.stderr
    assert "c1 report-run hd1" in calls(project)
    (project / "raw/c1/sphere.toml").write_text("mass = 14.0\n")
    for run in ("hs1", "hs2"):
        (project / f"fail-{run}").unlink()
    built(project)


def test_a_truth_file_rebuilds_the_identification_page_only(project):
    """The manifest's truth (shown beside the identified estimates) feeds that page alone:
    editing it rebuilds the page, not the identification (touching it rebuilds nothing); a
    missing file is named with the key, and only the page is attempted."""
    manifest = project / "raw/c1/campaign.toml"
    manifest.write_text('truth = "truth.toml"\n' + manifest.read_text())
    truth = project / "raw/c1/truth.toml"
    truth.write_text("[vehicles.standard]\nlinear_damping_factor = [1, 1, 1, 1, 1, 1]\n")
    built(project)
    calls(project)
    touch_later(truth)
    built(project)
    assert calls(project) == []  # by content: the same bytes rebuild nothing
    truth.write_text(truth.read_text().replace("[1, 1, 1, 1, 1, 1]", "[1, 1, 2, 1, 1, 1]"))
    touch_later(truth)
    built(project)
    assert calls(project) == ["c1 report-identify"]
    truth.unlink()
    r = make(project)
    assert ("error: raw/c1/truth.toml: file not found (named by truth in "
            "raw/c1/campaign.toml)") in r.stderr
    # only the page is attempted (the real report-identify then fails with the same line,
    # tests/identify/test_truth_key.py); nothing else depends on the file
    assert calls(project) == ["c1 report-identify"]


def test_an_unparsable_manifest_fails_its_campaign_only(project):
    (project / "raw/c2").mkdir()
    (project / "raw/c2/campaign.toml").write_text("[runs.x\nkind = 1\n")
    r = make(project, "-k")
    assert r.returncode != 0
    assert "error: raw/c2/campaign.toml: not valid TOML" in r.stderr
    assert set(CAMPAIGN_PAGES) <= set(calls(project))  # c1 was built
    write_campaign(project / "raw/c2")
    built(project)
    assert "c2 report-campaign" in calls(project)


def tree(project: Path) -> dict[str, tuple[int, str]]:
    """Every file and folder under the project (symlinks not followed): mtime and content."""
    out = {}
    for folder, dirs, files in os.walk(project):
        for name in dirs + files:
            p = Path(folder, name)
            st = p.lstat()
            data = p.read_bytes() if p.is_file() and not p.is_symlink() else b""
            out[str(p.relative_to(project))] = (st.st_mtime_ns, hashlib.sha256(data).hexdigest())
    return out


def test_dry_run_writes_nothing(tmp_path):
    empty = scratch(tmp_path / "empty")  # raw/ holds no campaign: plain make would make the demo
    before = tree(empty)
    r = make(empty, "-n")
    assert r.returncode == 0, r.stderr
    assert tree(empty) == before
    project = scratch(tmp_path / "p")
    (project / "raw/c1").mkdir()
    write_campaign(project / "raw/c1")
    built(project)
    calls(project)
    edit(project / "raw/c1/campaign.toml", 'notes = "first"', 'notes = "second"')
    change_later(project / "raw/c1/hs2.bag")
    before = tree(project)
    r = make(project, "-n")
    assert r.returncode == 0, r.stderr
    assert "c1/hs2" in r.stdout and "is out of date" in r.stdout
    assert tree(project) == before
    assert make(project, "-q").returncode != 0 and tree(project) == before


def test_campaign_target_prints_where_the_report_is(project):
    r = make(project, "campaign-c1")
    assert r.returncode == 0, r.stderr
    assert r.stdout.splitlines()[-1] == "report: reports/c1/index.html"
    assert (project / "reports/c1/index.html").exists()
    help_text = make(project, "help").stdout
    assert "campaign-NAME" in help_text and "campaign-c1" in help_text


def test_the_demo_is_made_only_when_raw_holds_no_campaign(project, tmp_path):
    built(project)
    assert "synth" not in calls(project) and not (project / "raw/demo").exists()
    empty = scratch(tmp_path / "empty")
    r = make(empty)
    assert r.returncode == 0, r.stderr
    assert r.stdout.splitlines()[-1] == "report: reports/demo/index.html"
    assert calls(empty, rules=True).count("rules") == 1  # the demo is in the first rules
    r = make(project, "demo")  # asked for: built beside the user's campaign, and only it
    assert r.returncode == 0, r.stderr
    assert r.stdout.splitlines()[-1] == "report: reports/demo/index.html"
    got = calls(project)
    assert "synth" in got and not any(c.startswith("c1 ") for c in got)


def test_processed_and_reports_folders_are_honoured(project):
    built(project, "PROCESSED=out/p", "REPORTS=out/r")
    assert (project / "out/r/c1/index.html").exists()
    assert (project / "out/p/c1/hs1/sim.parquet").exists()
    assert (project / "out/p/c1/hs1/.settings/simulate.json").exists()
    assert not (project / "processed").exists() and not (project / "reports").exists()


def test_rules_for_named_files(project):
    rules = render_rules([project / "raw/c1/campaign.toml"], project)
    sim = next(line for line in rules.text.splitlines()
               if line.startswith("processed/c1/hd1/sim.parquet:"))
    for raw in ("raw/c1/hd.toml", "raw/c1/standard.toml", "raw/c1/fits/t200.json"):
        # a file no rule writes stands as its content signature
        assert f"processed/.signatures/{raw}.sha256" in sim.split(), raw
        assert raw not in sim.split(), raw
    for dep in ("processed/c1/th1/thrust_fit.json", "processed/c1/hd1/.settings/simulate.json"):
        assert dep in sim.split(), dep
    assert "campaign.toml" not in sim  # the settings stamp stands for the manifest
    for page in ("hs1", "hd1"):  # it draws the identified simulation: after the identification
        rule = next(line for line in rules.text.splitlines()
                    if line.startswith(f"reports/c1/runs/{page}.html:"))
        assert "processed/c1/identify/identification.json" in rule.split(), page
    files = scenario_files(project / "raw/c1/hd.toml")
    named, tomls = files.references, files.tomls
    assert [(n.path.name, n.key) for n in named] == [
        ("standard.toml", "modules.A.params"), ("t200.json", "thrusters[0].fit"),
        ("standard.toml", "modules.B.params"), ("t200.json", "thrusters[0].fit")]
    assert {p.name for p in tomls} == {"hd.toml", "standard.toml"}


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
    for stage, command in (("ingest", "ingest"), ("simulate", "runsim"), ("compare", "compare"),
                           ("report", "report")):
        commands = [f for f in stage_sources(stage, project_root)
                    if f.startswith("pipeline/commands/")]
        assert commands == [f"pipeline/commands/{command}.py"], stage  # not another stage's CLI


def test_stage_sources_follow_imports_inside_functions(tmp_path):
    from pipeline.rules.makerules import STAGE_COMMANDS

    body = {"ingest": "def run():\n    import pipeline.b.c\n",
            "filter": "from pipeline.b import L\n",
            "compare": "from pipeline.commands.runsim import helper\n"}
    for stage, command in STAGE_COMMANDS.items():
        f = tmp_path / command
        f.parent.mkdir(parents=True, exist_ok=True)
        f.write_text(body.get(stage, ""))
    (tmp_path / "pipeline/commands/runsim.py").write_text("def run():\n    import pipeline.b.d\n")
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
    # a helper borrowed from another stage's CLI module does not make that stage's sources ours
    assert stage_sources("compare", tmp_path) == ["pipeline/__init__.py",
                                                  "pipeline/commands/compare.py"]
