"""The stage registry (pipeline.core.stages) against what reads it: every stage has its CLI
commands and its make rules, each run kind's processed files (RunPaths) are what the
registry's stages write for it, and reconflab status and the report list the same
campaign-wide failures."""

from __future__ import annotations

import argparse
import re
from pathlib import Path

import pytest

from pipeline.cli import RUN_STAGES, build_parser, main
from pipeline.core import stages
from pipeline.core.layout import CampaignPaths, RunPaths, campaign_paths, run_paths
from pipeline.core.manifest import load_campaign
from pipeline.core.stages import (
    CAMPAIGN_RECORDED,
    HYDRODYNAMIC,
    HYDROSTATIC,
    MEASUREMENT,
    RECORDED,
    REPORT,
    RUN_KINDS,
    STAGES,
    THRUST,
)
from pipeline.core.status import StageStatus, campaign_failures, write_status
from pipeline.rules.makerules import render_rules

ROOT = Path(__file__).resolve().parents[1]

# one run of every kind, a hydrodynamic run without a PWM topic, identification and a sweep
MANIFEST = """
[vehicles.standard]
params = "standard.toml"

[identify]

[uncertainty]
samples = 4

[uncertainty.parameters]
"standard.linear_damping.N_r" = { dist = "uniform", rel = 0.3 }

[runs.hs]
kind = "hydrostatic"
files = ["hs.bag"]
scenario = "s.toml"
bodies = { A = "/A/pose" }

[runs.hd]
kind = "hydrodynamic"
files = ["hd.mcap"]
scenario = "s.toml"
bodies = { A = "/A/pose" }
pwm_topic = "/pwm"
pwm_channels = ["A.T1"]
thrust_fits = { "A.T1" = "th" }

[runs.hd_logless]
kind = "hydrodynamic"
files = ["hd.mcap"]
scenario = "s.toml"
bodies = { A = "/A/pose" }

[runs.still]
kind = "measurement"
files = ["hs.bag"]
bodies = { A = "/A/pose" }

[runs.th]
kind = "thrust"
vehicle = "standard"
files = ["th.csv"]
"""
FILES = {"s.toml": '[modules.A]\nparams = "standard.toml"\n', "standard.toml": "mass = 14.3\n",
         "hs.bag": "", "hd.mcap": "", "th.csv": ""}


@pytest.fixture(scope="module")
def project(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("registry")
    (root / "raw" / "c").mkdir(parents=True)
    (root / "raw" / "c" / "campaign.toml").write_text(MANIFEST)
    for name, text in FILES.items():
        (root / "raw" / "c" / name).write_text(text)
    return root


@pytest.fixture(scope="module")
def rules(project: Path) -> dict[str, tuple[list[str], str]]:
    """target -> (its prerequisites, its recipe line) of the campaign's stage rules."""
    text = render_rules([project / "raw/c/campaign.toml"], project, keep_going=True).text
    out = {}
    lines = text.splitlines()
    for i, line in enumerate(lines):
        if "$(RECONFLAB)" in (lines[i + 1] if i + 1 < len(lines) else "") and ":" in line:
            target, _, deps = line.partition(": ")
            out[target] = (deps.split(" | ")[0].split(), lines[i + 1])
    return out


def _subcommands() -> dict[str, argparse.ArgumentParser]:
    parser = build_parser()
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(action.choices)


def test_the_registry_is_in_flow_order_with_unique_names_and_commands():
    names = [s.name for s in STAGES]
    assert len(set(names)) == len(names)
    commands = [c for s in STAGES for c in s.commands]
    assert len(set(commands)) == len(commands)
    assert names.index("ingest") < names.index("filter") < names.index("simulate") \
        < names.index("compare") < names.index("identify") < names.index("report")
    for s in STAGES:
        assert stages.stage(s.name) is s
        assert all(stages.stage_of_command(c) is s for c in s.commands)
        assert set(s.reads) <= set(RUN_KINDS) and set(s.writes) <= set(RUN_KINDS)
        if s.recorded:  # a run's own file or the campaign's: where its record lives
            assert bool(s.writes) != bool(s.campaign_writes), s.name
    assert stages.stage_of_command("rules") is None


def test_every_stage_command_is_a_cli_subcommand_of_the_stage_module():
    sub = _subcommands()
    for s in STAGES:
        assert (ROOT / s.module).is_file(), s.module
        for command in s.commands:
            assert command in sub, f"{s.name}: no `reconflab {command}`"
            func = sub[command].get_default("func")
            module = func.__module__.replace(".", "/") + ".py"
            assert module == s.module, (command, module)
        for argument in s.arguments:  # the inputs the CLI checks for failed upstream stages
            assert any(argument == a.dest for a in sub[s.command]._actions), (s.name, argument)


def test_the_cli_records_exactly_the_recorded_stages():
    assert {s.command: (s.name, s.arguments) for s in RECORDED} == RUN_STAGES
    assert [s.name for s in CAMPAIGN_RECORDED] == ["identify", "uncertainty"]
    # what the commands have always recorded (the status records' stage names)
    assert RUN_STAGES == {
        "ingest-run": ("ingest", ()), "filter-run": ("filter", ("input",)),
        "quality-run": ("quality", ("raw", "filtered")), "thrust-run": ("thrust", ("input",)),
        "simulate-run": ("simulate", ("measured", "pwm", "fit")),
        "compare-run": ("compare", ("sim", "measured")),
        "identify": ("identify", ()), "uncertainty": ("uncertainty", ())}


def test_every_stage_has_its_make_rules(project, rules):
    campaign = load_campaign(project / "raw/c/campaign.toml", {})
    paths = campaign_paths(campaign, "processed")
    called = {recipe.split("$(RECONFLAB) ")[1].split()[0] for _, recipe in rules.values()}
    assert called == {c for s in STAGES for c in s.commands}
    for name, run in campaign.runs.items():
        files = paths.runs[name]
        for s in STAGES:
            for role in s.writes.get(run.kind, ()):
                target = getattr(files, role)
                if target is None:  # a hydrodynamic run without a PWM topic has no pwm
                    assert (name, role) == ("hd_logless", "pwm")
                    continue
                deps, recipe = rules[target]
                assert f"$(RECONFLAB) {s.command} " in recipe, (target, recipe)
                assert recipe.startswith("\t-") == s.recorded, target  # make goes on
                assert f"$(SRC_{s.name.upper()})" in deps, target
                for needed in s.reads.get(run.kind, ()):
                    if getattr(files, needed) is not None:
                        assert getattr(files, needed) in deps, (target, needed)
        page_deps, recipe = rules[f"reports/c/runs/{run.slug}.html"]
        assert f"$(RECONFLAB) {REPORT.command} " in recipe
        assert [getattr(files, r) for r in REPORT.reads[run.kind]] == [
            d for d in page_deps if d.startswith(files.folder + "/")
            and not d.startswith(files.folder + "/.")]
    pages = {REPORT: "reports/c/index.html", stages.SENSITIVITY: "reports/c/sensitivity.html"}
    for s in STAGES:
        if s.per_run:
            continue
        target = paths.output(s.campaign_writes[0]) if s.campaign_writes else pages[s]
        deps, recipe = rules[target]
        assert any(f"$(RECONFLAB) {c} " in recipe for c in s.commands), recipe
        assert recipe.startswith("\t-") == s.recorded
        for role in s.campaign_reads:
            assert paths.output(role) in deps, (s.name, role)
        if s is REPORT:  # its run inputs are the run pages' (above)
            continue
        for name, run in campaign.runs.items():
            for role in s.reads.get(run.kind, ()):
                if (f := getattr(paths.runs[name], role)) is not None:
                    assert f in deps, (s.name, name, role)


@pytest.mark.parametrize("kind", RUN_KINDS)
def test_run_paths_are_what_the_stages_write_for_the_kind(project, kind):
    campaign = load_campaign(project / "raw/c/campaign.toml", {})
    run = next(r for r in campaign.runs.values() if r.kind == kind)
    files = run_paths(campaign, run, "processed")
    written = [role for s in STAGES for role in s.writes.get(kind, ())]
    assert set(files.roles()) == set(written)
    assert files.folder == f"processed/c/{run.slug}"
    for role, path in files.roles().items():
        assert path.startswith(files.folder + "/") and files.need(role) == path
    for role in {"mocap", "sim", "loadcell", "fit"} - set(written):
        assert getattr(files, role) is None
        with pytest.raises(ValueError, match=role):
            files.need(role)


def test_run_paths_by_kind(project):
    campaign = load_campaign(project / "raw/c/campaign.toml", {})
    thrust = run_paths(campaign, campaign.runs["th"], "p")
    assert thrust == RunPaths("p/c/th", loadcell="p/c/th/loadcell.parquet",
                              loadcell_filtered="p/c/th/loadcell_filtered.parquet",
                              fit="p/c/th/thrust_fit.json")
    still = run_paths(campaign, campaign.runs["still"], "p")
    assert still.outputs() == ("p/c/still/mocap.parquet", "p/c/still/mocap_filtered.parquet",
                               "p/c/still/quality.json")
    hd = run_paths(campaign, campaign.runs["hd"], "p")
    assert hd.outputs() == tuple(f"p/c/hd/{f}" for f in (
        "mocap.parquet", "mocap_filtered.parquet", "quality.json", "pwm.parquet",
        "sim.parquet", "comparison.json"))  # flow order: a failure is the first failed one
    assert run_paths(campaign, campaign.runs["hd_logless"], "p").pwm is None
    assert run_paths(campaign, campaign.runs["hs"], "p").pwm is None
    c = campaign_paths(campaign, "p")
    assert isinstance(c, CampaignPaths) and list(c.runs) == list(campaign.runs)
    assert (c.summary, c.identification, c.uncertainty) == (
        "p/c/summary.json", "p/c/identify/identification.json",
        "p/c/uncertainty/uncertainty.json")
    with pytest.raises(ValueError):
        c.output("folder")


def test_status_and_the_report_list_the_same_campaign_failures(tmp_path, capsys):
    from pipeline.report import inputs

    (tmp_path / "c").mkdir()
    (tmp_path / "c" / "campaign.toml").write_text(MANIFEST)
    campaign = load_campaign(tmp_path / "c" / "campaign.toml", {})
    paths = campaign_paths(campaign, tmp_path / "p")
    for s in CAMPAIGN_RECORDED:
        write_status(StageStatus(s.name, paths.output(s.campaign_writes[0]), "failed",
                                 f"{s.name} broke"))
    listed = campaign_failures(paths)
    assert list(listed) == [s.name for s in CAMPAIGN_RECORDED]
    # the report's campaign data takes them from the same function
    assert inputs.campaign_failures is campaign_failures
    assert main(["status", str(tmp_path / "c" / "campaign.toml"), "--processed",
                 str(tmp_path / "p")]) == 2
    err = capsys.readouterr().err
    assert re.findall(r"^failed: c \((\w+)\): (\w+) broke$", err, re.M) == [
        (s.name, s.name) for s in CAMPAIGN_RECORDED]


def test_the_kinds_are_named_once():
    assert RUN_KINDS == (HYDROSTATIC, HYDRODYNAMIC, THRUST, MEASUREMENT)
    from pipeline.core import manifest
    from pipeline.identify import settings

    assert manifest.RUN_KINDS is RUN_KINDS and settings.MOTION_KINDS is stages.MOTION_KINDS


DOC = ROOT / "docs" / "architecture.md"
TABLE_START = "<!-- stage table: generated from pipeline/core/stages.py (tests/test_stages.py) -->"
TABLE_END = "<!-- end of the stage table -->"


def stage_table(campaign_dir: Path) -> str:
    """docs/architecture.md's stage table, from the registry (file names from the layout)."""
    campaign = load_campaign(campaign_dir / "campaign.toml", {})
    paths = campaign_paths(campaign, "processed")
    files: dict[str, str] = {}
    for run_files in paths.runs.values():
        files.update({role: Path(p).name for role, p in run_files.roles().items()})

    def roles(by_kind, what: str, always: bool = False) -> str:
        groups: dict[tuple[str, ...], list[str]] = {}
        for kind in RUN_KINDS:
            if kind in by_kind:
                groups.setdefault(tuple(by_kind[kind]), []).append(kind)
        text = [(", ".join(f"`{files[r]}`" for r in rs) or what, kinds)
                for rs, kinds in groups.items()]
        if len(text) == 1 and not always:
            return text[0][0]
        return "; ".join(f"{'/'.join(kinds)}: {t}" for t, kinds in text)

    lines = ["| stage | commands | runs | reads | writes | recorded | does |",
             "|---|---|---|---|---|---|---|"]
    for s in STAGES:
        commands = ", ".join(f"`{c}`" for c in s.commands)
        if s.per_run:
            runs = ", ".join(s.kinds) if len(s.kinds) < len(RUN_KINDS) else "every run"
            reads, writes = roles(s.reads, "raw files"), roles(s.writes, "")
        else:
            runs = "campaign" if not s.reads or s is not REPORT else "every run; campaign"
            reads = "; ".join(filter(None, [
                roles(s.reads, "", always=True) if s.reads else "",
                ", ".join(f"`{Path(paths.output(r)).relative_to(paths.folder)}`"
                          for r in s.campaign_reads)]))
            writes = ", ".join(f"`{Path(paths.output(r)).relative_to(paths.folder)}`"
                               for r in s.campaign_writes) or "pages under reports/"
        lines.append(f"| {s.name} | {commands} | {runs} | {reads} | {writes} | "
                     f"{'yes' if s.recorded else 'no'} | {s.about} |")
    return "\n".join(lines)


def test_the_architecture_doc_lists_the_registry(project):
    text = DOC.read_text(encoding="utf-8")
    assert TABLE_START in text and TABLE_END in text, "docs/architecture.md: no stage table"
    shown = text.split(TABLE_START)[1].split(TABLE_END)[0].strip()
    expected = stage_table(project / "raw" / "c")
    assert shown == expected, f"docs/architecture.md's stage table is stale; it reads:\n{expected}"


# modules rewritten alongside the registry: they take the names when they land
KIND_LITERALS_PENDING: set[str] = set()


def _kind_literals(source: str) -> list[int]:
    """Lines comparing a kind (``x.kind``, ``kind``, ``x["kind"]``) with a run kind spelled
    as a string, keying a dict by one (``thrust`` aside: also a column's name) or offering
    them as choices."""
    import ast

    def is_kind(node: ast.AST, words: tuple[str, ...] = RUN_KINDS) -> bool:
        if isinstance(node, ast.Constant):
            return node.value in words
        if isinstance(node, (ast.Tuple, ast.List, ast.Set)):
            return any(is_kind(e, words) for e in node.elts)
        return False

    def names_a_kind(node: ast.AST) -> bool:
        return ((isinstance(node, ast.Attribute) and node.attr == "kind")
                or (isinstance(node, ast.Name) and node.id == "kind")
                or (isinstance(node, ast.Subscript) and isinstance(node.slice, ast.Constant)
                    and node.slice.value == "kind"))

    unambiguous = tuple(k for k in RUN_KINDS if k != THRUST)
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Compare):
            operands = (node.left, *node.comparators)
            if any(names_a_kind(n) for n in operands) and any(is_kind(n) for n in operands):
                found.append(node.lineno)
        elif isinstance(node, ast.Dict) and any(
                k is not None and is_kind(k, unambiguous) for k in node.keys):
            found.append(node.lineno)
        elif isinstance(node, ast.keyword) and node.arg == "choices" and is_kind(node.value):
            found.append(node.value.lineno)
    return sorted(found)


def test_the_run_kinds_are_compared_by_their_names():
    spelled = {}
    for path in sorted((ROOT / "pipeline").rglob("*.py")):
        rel = str(path.relative_to(ROOT))
        if rel != "pipeline/core/stages.py" and (
                lines := _kind_literals(path.read_text(encoding="utf-8"))):
            spelled[rel] = lines
    assert set(spelled) <= KIND_LITERALS_PENDING, {
        f: lines for f, lines in spelled.items() if f not in KIND_LITERALS_PENDING}
    # the checker sees each spelling (so the test can fail), and not a column named thrust
    probe = ('if run.kind == "thrust": pass\nif d["kind"] in ("hydrostatic", "x"): pass\n'
             'e = {"measurement": 1}\np.add_argument("--k", choices=("hydrodynamic",))\n'
             'c = {"pwm": 1, "thrust": 2}\nif col == "thrust": pass\n')
    assert _kind_literals(probe) == [1, 2, 3, 4]
