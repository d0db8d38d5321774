"""A corpus of hostile input, met as a user meets it: through the manifest and `make -k`.

One project is built once per session (tests/hostile/_hostile_base.py): campaign `lab` holds good
runs of every container and format (ROS1 bag, ROS2 sqlite3 and mcap, QTM TSV, CSV pose, a
load-cell log) beside one broken run per data case and per run-level manifest case, and
runs with hostile names; each manifest-level case is a campaign of its own (plus two
campaign folders whose names differ only in `-` and `_`). A single `make -k -j2` builds it
all. Each case then checks the house contract (PREAMBLE):

- one line naming the file (and the manifest key where one names it), in the stage's status
  record and in make's output;
- exit status 2: the stage's own command (re-run from its recipe in processed/rules.mk) and
  make's final status;
- nothing partial: no output of the failing stage, no temporary file left anywhere;
- the other runs of the campaign still build (their outputs exist), and so do the other
  campaigns;
- raw/ unchanged (SHA-256 of every file before and after);
- hostile names escaped in the HTML and safe on disk (no path outside processed/ and
  reports/, no file name outside [A-Za-z0-9_.-]).
"""

from __future__ import annotations

import hashlib
import html
import json
import os
import re
import shlex
import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path

import _hostile_base as base
import pytest

from pipeline.core.manifest import run_slug

PROJECT_ROOT = Path(__file__).resolve().parents[2]
RECONFLAB = PROJECT_ROOT / ".venv" / "bin" / "reconflab"

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(shutil.which("make") is None, reason="needs GNU make"),
    pytest.mark.skipif(not (PROJECT_ROOT / ".venv/.installed").exists(),
                       reason="needs the project's .venv (run `make setup`)"),
]


@dataclass(frozen=True)
class RunCase:
    """A broken run of campaign `lab`: its table, the raw file it needs, what must fail."""

    name: str  # the run name (= test id)
    table: str  # the manifest text of the run
    stage: str  # the stage that must fail (status record `stage`)
    output: str  # that stage's output file name
    names: tuple[str, ...]  # what the one line must name (file, key)
    raw: tuple[tuple[str, bytes | str], ...] = ()  # files to write (relative to raw/lab)


def _bytes(rel: str) -> bytes:
    return (LAB / rel).read_bytes()


LAB: Path = Path()  # set by the session fixture before the cases' files are made


def _damaged_cases() -> list[tuple[str, str, str, str, str]]:
    """(case, source file, container, file name, how) of every damaged container/format."""
    out = []
    for fmt, src, ext in (("ros1", "ok.bag", ".bag"),
                          ("db3", "ok_db3/ok_db3.db3", ".db3"),
                          ("mcap", "ok_mcap/ok_mcap.mcap", ".mcap"),
                          ("qtm", "ok.tsv", ".tsv"),
                          ("csv", "ok.csv", ".csv"),
                          ("loadcell", "thrust_ok.csv", ".csv")):
        for how in ("empty", "truncated", "corrupt"):
            out.append((f"{fmt}_{how}", src, fmt, f"{fmt}_{how}{ext}", how))
    return out


def run_cases() -> list[RunCase]:
    """Every run-level case (data and manifest) of campaign `lab`."""
    cases = []
    for case, src, fmt, fname, how in _damaged_cases():
        if fmt == "loadcell":
            cases.append(RunCase(case, base.thrust(case, fname), "ingest", "loadcell.parquet",
                                 (fname,), ((fname, ("damage", src, how)),)))
            continue
        bodies = '{ A = "rov" }' if fmt in ("qtm", "csv") else None
        extra = base.CSV_RUN.format(key=case) if fmt == "csv" else ""
        table = base.measurement(case, fname, **({"bodies": bodies} if bodies else {}),
                                 extra=extra)
        cases.append(RunCase(case, table, "ingest", "mocap.parquet", (fname,),
                             ((fname, ("damage", src, how)),)))
    qtm_wrong = base.qtm_text().replace("BODY_NAMES\trov", "BODY_NAME\trov")
    cols_wrong = base.qtm_text().replace("rov X\tY\tZ", "rov X\tY\tZed")
    cases += [
        RunCase("qtm_wrong_header", base.measurement("qtm_wrong_header", "wrong_header.tsv",
                                                     '{ A = "rov" }'),
                "ingest", "mocap.parquet", ("wrong_header.tsv",),
                (("wrong_header.tsv", qtm_wrong),)),
        RunCase("qtm_wrong_columns", base.measurement("qtm_wrong_columns", "wrong_cols.tsv",
                                                      '{ A = "rov" }'),
                "ingest", "mocap.parquet", ("wrong_cols.tsv",), (("wrong_cols.tsv", cols_wrong),)),
        RunCase("csv_all_nan", base.measurement("csv_all_nan", "all_nan.csv", '{ A = "rov" }',
                                                base.CSV_RUN.format(key="csv_all_nan")),
                "ingest", "mocap.parquet", ("all_nan.csv",),
                (("all_nan.csv", base.pose_csv_text(nan=True)),)),
        RunCase("topic_without_messages", base.measurement("topic_without_messages",
                                                           "silent.bag"),
                "ingest", "mocap.parquet", ("silent.bag", "/B/pose")),
        RunCase("loadcell_one_plateau", base.thrust("loadcell_one_plateau", "one_level.csv"),
                "thrust", "thrust_fit.json", ("one_level.csv", "runs.loadcell_one_plateau.files"),
                (("one_level.csv", base.loadcell_text([1650.0], dwell_s=10.0)),)),
        RunCase("missing_raw_file", base.measurement("missing_raw_file", "nowhere.bag"),
                "ingest", "mocap.parquet", ("nowhere.bag", "runs.missing_raw_file.files")),
        RunCase("topic_not_in_bag", base.measurement("topic_not_in_bag", "ok.bag",
                                                     '{ A = "/A/pose", B = "/Z/pose" }'),
                "ingest", "mocap.parquet", ("ok.bag", "/Z/pose", "runs.topic_not_in_bag.bodies")),
        RunCase("scenario_missing", '\n[runs.scenario_missing]\nkind = "hydrostatic"\n'
                'files = ["ok.bag"]\nscenario = "nope.toml"\n'
                'bodies = { A = "/A/pose", B = "/B/pose" }\n',
                "ingest", "mocap.parquet", ("nope.toml", "runs.scenario_missing.scenario")),
        RunCase("vehicle_file_missing", base.thrust("vehicle_file_missing", "thrust_ok.csv",
                                                    "gone"),
                "ingest", "loadcell.parquet", ("gone_vehicle.toml", "vehicles.gone.params")),
        RunCase("scenario_missing_vehicle",
                '\n[runs.scenario_missing_vehicle]\nkind = "hydrostatic"\nfiles = ["ok.bag"]\n'
                'scenario = "scen_gone_vehicle.toml"\n'
                'bodies = { A = "/A/pose", B = "/B/pose" }\n',
                "simulate", "sim.parquet",
                ("gone.toml", "modules.A.params", "scen_gone_vehicle.toml"),
                (("scen_gone_vehicle.toml", _scenario("gone.toml")),)),
        RunCase("scenario_bad_params",
                '\n[runs.scenario_bad_params]\nkind = "hydrostatic"\nfiles = ["ok.bag"]\n'
                'scenario = "scen_bad_params.toml"\n'
                'bodies = { A = "/A/pose", B = "/B/pose" }\n',
                "simulate", "sim.parquet", ("half.toml",),
                (("scen_bad_params.toml", _scenario("half.toml")),
                 ("half.toml", "mass = 14.0\n"))),
    ]
    return cases


def _scenario(vehicle: str) -> str:
    return (f'duration = 5.0\nrate = 50.0\n[modules.A]\nparams = "{vehicle}"\n'
            f'[modules.B]\nparams = "{vehicle}"\n'
            '[[joints]]\na = "A"\nb = "B"\nr_a = [0.0, 0.596, 0.0]\nr_b = [0.0, 0.0, 0.0]\n'
            'rpy_rel_deg = [90.0, 0.0, 0.0]\n[initial.A]\nposition = [0.0, 0.0, 1.0]\n'
            'rpy_deg = [0.0, 0.0, 0.0]\n')


GOOD_RUNS = {
    "ok_ros1": base.measurement("ok_ros1", "ok.bag"),
    "ok_db3": base.measurement("ok_db3", "ok_db3"),
    "ok_mcap": base.measurement("ok_mcap", "ok_mcap"),
    "ok_qtm": base.measurement("ok_qtm", "ok.tsv", '{ A = "rov" }'),
    "ok_csv": base.measurement("ok_csv", "ok.csv", '{ A = "rov" }', base.CSV_RUN.format(key="ok_csv")),
    "ok_thrust": base.thrust("ok_thrust", "thrust_ok.csv"),
    "ok_odd_file": base.measurement("ok_odd_file", "my file $x #1 it's%.csv", '{ A = "rov" }',
                                    base.CSV_RUN.format(key="ok_odd_file")),
}
GOOD_OUTPUTS = {"ok_thrust": "thrust_fit.json"}  # the others: quality.json

HOSTILE_FILE = "my file $x #1 it's%.csv"  # a raw file name make and the shell must carry
HOSTILE_NAMES = ["../escape", "a/b/../../c", 'quo"te\'s', "<script>alert(1)</script>",
                 "with space", "nön-ascii ø 雪"]


@dataclass(frozen=True)
class ManifestCase:
    """A campaign whose manifest cannot be used: its own target fails, naming file and key."""

    name: str  # campaign folder
    manifest: str
    names: tuple[str, ...]  # what the one line must name besides the manifest
    encoding: str = "utf-8"


def _collide() -> str:
    spaced = "a b"
    return run_slug(spaced)  # a name that is itself the slug of another


MANIFEST_CASES = [
    ManifestCase("m-syntax", '[runs.x\nkind = "measurement"\n', ("not valid TOML", "line 3")),
    ManifestCase("m-unknown-key", base.measurement("x", "ok.bag", extra='colour = "red"\n'),
                 ("runs.x.colour",)),
    ManifestCase("m-body-twice", '\n[runs.x]\nkind = "measurement"\nfiles = ["ok.bag"]\n'
                 'bodies = { A = "/A/pose", A = "/B/pose" }\n', ("A",)),
    ManifestCase("m-body-source-twice", base.measurement("x", "ok.bag",
                                                         '{ A = "/A/pose", B = "/A/pose" }'),
                 ("runs.x.bodies", "/A/pose")),
    ManifestCase("m-same-output", base.measurement("a b", "ok.bag")
                 + base.measurement(_collide(), "ok.bag"), ("runs.", _collide())),
    ManifestCase("m-vehicle-undefined", '\n[runs.t]\nkind = "thrust"\nvehicle = "nope"\n'
                 'files = ["thrust_ok.csv"]\n', ("runs.t.vehicle", "nope")),
    ManifestCase("m-kind-unknown", '\n[runs.x]\nkind = "hydrostatik"\nfiles = ["ok.bag"]\n',
                 ("runs.x.kind", "hydrostatik")),
    ManifestCase("m odd folder", base.measurement("x", "ok.bag"), ("rename it",)),
    ManifestCase("m-not-utf8", base.measurement("x", "ok.bag", extra='notes = "caf\xe9"\n'),
                 ("not valid TOML",), "latin-1"),
]
TWINS = ("twin-lab", "twin_lab")


@dataclass
class Built:
    root: Path
    make: subprocess.CompletedProcess  # lab and the twins
    make2: subprocess.CompletedProcess  # again, with the broken manifests added
    before: dict[str, str]
    after: dict[str, str]
    outside_before: set[str]
    outside_after: set[str]
    lab_before: dict[str, str]  # processed/ and reports/ of lab before make2
    lab_after: dict[str, str]


def _hashes(folder: Path) -> dict[str, str]:
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def _write_run_files(lab: Path, case: RunCase) -> None:
    for rel, content in case.raw:
        path = lab / rel
        if isinstance(content, tuple):
            _, src, how = content
            path.write_bytes(base.damaged((lab / src).read_bytes(), how))
        elif isinstance(content, bytes):
            path.write_bytes(content)
        else:
            path.write_text(content)


def _run_make(root: Path, log: Path) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if not k.startswith("MAKE")}
    env["RECONFLAB_THREADS"] = "1"
    r = subprocess.run(["make", "-C", str(root), "--no-print-directory", "-k", "-j2",
                        f"VENV={PROJECT_ROOT / '.venv'}", f"VENV_STAMP={root / '.venv-ready'}"],
                       capture_output=True, text=True, env=env, timeout=1200)
    log.write_text(r.stdout + "\n--- stderr ---\n" + r.stderr)
    return r


def _lab_outputs(root: Path) -> dict[str, str]:
    return {**_hashes(root / "processed" / "lab"), **_hashes(root / "reports" / "lab")}


@pytest.fixture(scope="session")
def built(tmp_path_factory) -> Built:
    global LAB
    top = tmp_path_factory.mktemp("hostile")
    root = top / "project"
    root.mkdir()
    for name in ("Makefile", "pyproject.toml", "model", "pipeline"):
        (root / name).symlink_to(PROJECT_ROOT / name)
    (root / ".venv-ready").touch()
    raw = root / "raw"
    LAB = raw / "lab"
    base.write_good_files(LAB)
    shutil.copy(LAB / "ok.csv", LAB / HOSTILE_FILE)
    text = base.BASE_MANIFEST + "".join(GOOD_RUNS.values())
    for case in run_cases():
        _write_run_files(LAB, case)
        text += case.table
    for name in HOSTILE_NAMES:
        text += base.measurement(name, "ok.bag")
    (LAB / "campaign.toml").write_text(text)
    for twin in TWINS:
        folder = raw / twin
        folder.mkdir()
        shutil.copy(LAB / "ok.csv", folder / "ok.csv")
        (folder / "campaign.toml").write_text(
            f'[campaign]\nname = "<img src=x onerror=alert(1)> {twin}"\n'
            + base.measurement("r", "ok.csv", '{ A = "rov" }', base.CSV_RUN.format(key="r")))
    logs = top / "logs"
    logs.mkdir()

    def outside() -> set[str]:
        return {str(p) for p in top.rglob("*")
                if root not in p.parents and p != root and logs not in p.parents}

    outside_before = outside()
    before = _hashes(raw)
    r = _run_make(root, logs / "make1.log")
    lab_before = _lab_outputs(root)
    for case in MANIFEST_CASES:
        folder = raw / case.name
        folder.mkdir()
        for f in ("ok.bag", "thrust_ok.csv", "std.toml"):
            shutil.copy(LAB / f, folder / f)
        head = "" if "[vehicles" in case.manifest else '[vehicles.std]\nparams = "std.toml"\n'
        (folder / "campaign.toml").write_bytes((head + case.manifest).encode(case.encoding))
    before.update(_hashes(raw))
    r2 = _run_make(root, logs / "make2.log")
    return Built(root, r, r2, before, _hashes(raw), outside_before, outside(), lab_before,
                 _lab_outputs(root))


def _status(root: Path, run: str, output: str) -> dict:
    path = root / "processed" / "lab" / run_slug(run) / ".status" / f"{output}.json"
    assert path.exists(), f"no status record {path}"
    return json.loads(path.read_text())


def _rerun_stage(root: Path, output: Path, tmp: Path) -> subprocess.CompletedProcess:
    """The stage's own command, from its make recipe, with --out moved to ``tmp``."""
    rules = (root / "processed" / "rules.mk").read_text().splitlines()
    rel = str(output.relative_to(root))
    line = next(x for x in rules if x.startswith("\t-$(RECONFLAB)") and f"--out '{rel}'" in x)
    argv = shlex.split(line.strip().removeprefix("-$(RECONFLAB)"))
    argv[argv.index("--out") + 1] = str(tmp / output.name)
    env = {k: v for k, v in os.environ.items() if not k.startswith("MAKE")}
    return subprocess.run([str(RECONFLAB), *argv], cwd=root, capture_output=True, text=True,
                          env=env, timeout=300)


# --- the build as a whole --------------------------------------------------------------------

def test_make_exits_2_and_leaves_raw_and_the_rest_of_the_disk_alone(built):
    log = built.make.stdout[-3000:] + built.make.stderr[-6000:]
    assert built.make.returncode == 2, log
    assert f"{len(run_cases())} run(s) failed; the campaign pages list them" in built.make.stderr
    assert built.make2.returncode == 2, built.make2.stderr[-4000:]
    good = {k: v for k, v in built.lab_before.items() if k.startswith(tuple(GOOD_RUNS))}
    assert good and {k: built.lab_after.get(k) for k in good} == good  # the good runs: untouched
    assert built.after == built.before
    assert built.outside_after == built.outside_before  # `../escape` wrote nothing outside
    leftovers = [p for d in ("processed", "reports") for p in (built.root / d).rglob("*")
                 if re.search(r"\.tmp|\.part|~$", p.name)]
    assert not leftovers


def test_the_good_runs_and_the_campaign_pages_still_build(built):
    processed = built.root / "processed" / "lab"
    for run in GOOD_RUNS:
        out = processed / run / GOOD_OUTPUTS.get(run, "quality.json")
        assert out.exists(), (run, built.make.stderr[-4000:])
        assert (built.root / "reports" / "lab" / "runs" / f"{run}.html").exists()
    index = (built.root / "reports" / "lab" / "index.html").read_text()
    assert "Runs that failed" in index
    assert "gone_vehicle.toml (not used:" in index  # a vehicle whose file is gone: shown
    summary = json.loads((processed / "summary.json").read_text())
    failed = {n for n, r in summary["runs"].items() if r.get("failed")}
    assert failed == {c.name for c in run_cases()}


# --- broken runs -------------------------------------------------------------------------

@pytest.mark.parametrize("case", run_cases(), ids=lambda c: c.name)
def test_broken_run(built, case, tmp_path):
    root = built.root
    st = _status(root, case.name, case.output)
    assert st["outcome"] == "failed" and st["stage"] == case.stage, st
    error = st["error"]
    assert "\n" not in error
    for name in case.names:
        assert name in error, (name, error)
    out = root / "processed" / "lab" / run_slug(case.name) / case.output
    assert not out.exists() and not Path(f"{out}.provenance.json").exists()
    lines = [x for x in built.make.stderr.splitlines() if x.startswith(f"failed: lab/{case.name} (")]
    assert lines == [f"failed: lab/{case.name} ({case.stage}): {error}"], lines
    if "file not found (named by " in error:
        # a file the manifest or a scenario names: said once, by the stage, as make names it
        file = error.split(":", 1)[0]
        said = [x for x in built.make.stderr.splitlines()
                if x.startswith("error:") and Path(x[7:].split(":", 1)[0]).name == Path(file).name]
        assert said == [f"error: {error}"], said
        assert file.startswith("raw/lab/"), error
    r = _rerun_stage(root, out, tmp_path)
    assert r.returncode == 2, r.stderr
    msg = [x for x in r.stderr.splitlines() if x.strip()]
    assert msg == [f"error: {error}"] or (len(msg) == 1 and msg[0].startswith("error:")), msg
    # nothing partial: only the failed attempt's status record beside the absent output
    assert [p.name for p in tmp_path.iterdir()] == [".status"]
    again = json.loads((tmp_path / ".status" / f"{case.output}.json").read_text())
    assert again["outcome"] == "failed"
    page = (root / "reports" / "lab" / "runs" / f"{run_slug(case.name)}.html").read_text()
    assert "Build failed" in page and html.escape(error, quote=False).split(":")[0] in page


# --- hostile names -------------------------------------------------------------------------

@pytest.mark.parametrize("name", HOSTILE_NAMES)
def test_hostile_run_name_builds_escaped_and_safe_on_disk(built, name):
    root = built.root
    slug = run_slug(name)
    assert re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9_.-]*", slug) and "/" not in slug
    assert (root / "processed" / "lab" / slug / "quality.json").exists()
    page = (root / "reports" / "lab" / "runs" / f"{slug}.html").read_text()
    index = (root / "reports" / "lab" / "index.html").read_text()
    for text in (page, index):
        assert "<script>alert(1)" not in text
        if re.search(r"[<>\"']", name):
            assert name not in text  # only ever escaped
        assert name in html.unescape(text)
    for d in ("processed", "reports"):
        for p in (root / d).rglob("*"):
            assert p.resolve().is_relative_to(root / d)
            assert re.fullmatch(r"[A-Za-z0-9_.+-]+", p.name), p


def test_campaign_folders_that_differ_in_dash_and_underscore_stay_apart(built):
    root = built.root
    for twin in TWINS:
        q = root / "processed" / twin / "r" / "quality.json"
        assert q.exists(), built.make.stderr[-3000:]
        index = (root / "reports" / twin / "index.html").read_text()
        assert "<img src=x" not in index and "&lt;img src=x" in index
        assert twin in index
    a, b = ((root / "processed" / t / "r" / "mocap.parquet") for t in TWINS)
    assert a.exists() and b.exists() and a.resolve() != b.resolve()
    # each campaign target lists its own folder's outputs, under a variable of its own
    rules = (root / "processed" / "rules.mk").read_text()
    defined = re.findall(r"^(CAMPAIGN_\S+) :=", rules, re.M)
    assert len(defined) == len(set(defined))
    for twin in TWINS:
        var = re.search(rf"^campaign-{twin}: \$\((\S+)\)$", rules, re.M).group(1)
        value = re.search(rf"^{re.escape(var)} := (.*)$", rules, re.M).group(1)
        assert value.split() and all(t.startswith(f"reports/{twin}/") for t in value.split())


# --- manifests that cannot be used ---------------------------------------------------------

@pytest.mark.parametrize("case", MANIFEST_CASES, ids=lambda c: c.name)
def test_broken_manifest_fails_its_own_campaign(built, case):
    root = built.root
    manifest = f"raw/{case.name}/campaign.toml"
    lines = [x for x in built.make2.stderr.splitlines()
             if f"raw/{case.name}" in x and x.startswith(("error:", "failed:"))]
    assert len(lines) == 1, built.make2.stderr[-4000:]
    assert f"campaign-{run_slug(case.name)}] Error 2" in built.make2.stderr
    for name in case.names:
        assert any(name in x for x in lines), (name, lines)
    assert not (root / "reports" / case.name).exists()
    assert not list((root / "processed" / case.name).rglob("*.parquet"))
    r = subprocess.run([str(RECONFLAB), "status", manifest, "--processed", "processed"],
                       cwd=root, capture_output=True, text=True, timeout=300)
    assert r.returncode == 2
