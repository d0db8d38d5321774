"""Generate the per-run make rules from campaign manifests.

The Makefile includes the generated file: every output under processed/<campaign>/<run>/
depends on that run's raw files, on the manifest and on the source of the stage that makes
it, so touching one raw file rebuilds only that run and what depends on it (the campaign
summary and the report). The rules call the CLI through ``$(RECONFLAB)``.
"""

from __future__ import annotations

import ast
from collections.abc import Iterable, Sequence
from pathlib import Path

from pipeline.core.layout import run_outputs
from pipeline.core.manifest import Campaign

#: The CLI module of each stage; a stage's sources are the project modules it imports,
#: followed transitively (imports inside functions included), plus its package data.
STAGE_COMMANDS: dict[str, str] = {
    "ingest": "pipeline/commands/ingest.py",
    "filter": "pipeline/commands/filter.py",
    "thrust": "pipeline/commands/thrust.py",
    "simulate": "pipeline/commands/runsim.py",
    "compare": "pipeline/commands/compare.py",
    "summary": "pipeline/commands/summary.py",
    "report": "pipeline/commands/report.py",
}
PROJECT_PACKAGES = ("pipeline", "model")
DATA_SUFFIXES = (".html", ".j2", ".css", ".toml", ".json")


def _module_file(name: str, root: Path) -> Path | None:
    base = root.joinpath(*name.split("."))
    for candidate in (base.with_suffix(".py"), base / "__init__.py"):
        if candidate.is_file():
            return candidate
    return None


def _is_type_checking(node: ast.AST) -> bool:
    test = getattr(node, "test", None)
    return isinstance(node, ast.If) and (
        (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING")
        or (isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"))


def _imported_modules(path: Path, root: Path, with_lazy: bool) -> dict[str, bool]:
    """The project modules a source file imports, each with whether its names are used
    (``import a.b.c`` uses c's names and runs a and a.b; ``from a import b`` uses a and a.b).

    Imports under ``if TYPE_CHECKING:`` name a package's lazily loaded exports (PEP 562):
    they count only when ``with_lazy``, i.e. when the package's own names are used.
    """
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    parts = list(path.relative_to(root).with_suffix("").parts)
    package = parts[:-1]  # a/b/c.py and a/b/__init__.py both live in package a.b
    itself = ".".join(package if parts[-1] == "__init__" else parts)
    found: dict[str, bool] = {}

    def add(name: str, used: bool) -> None:
        pieces = name.split(".")
        if pieces[0] not in PROJECT_PACKAGES:
            return
        for i in range(1, len(pieces)):
            found.setdefault(".".join(pieces[:i]), False)
        found[name] = found.get(name, False) or used

    def visit(node: ast.AST) -> None:
        for child in ast.iter_child_nodes(node):
            if _is_type_checking(child) and not with_lazy:
                continue
            if isinstance(child, ast.Import):
                for alias in child.names:
                    add(alias.name, True)
            elif isinstance(child, ast.ImportFrom):
                if child.level:
                    anchor = package[: len(package) - child.level + 1]
                    base = ".".join([*anchor, *([child.module] if child.module else [])])
                else:
                    base = child.module or ""
                if base != itself:  # `from . import d` in a package's own __init__
                    add(base, True)
                for alias in child.names:
                    add(f"{base}.{alias.name}", True)
            visit(child)

    visit(tree)
    return found


def stage_sources(stage: str, project_root: Path) -> list[str]:
    """The source files a stage runs (relative to the project root, sorted): its CLI module,
    every project module reachable through imports, and the data files beside them."""
    root = project_root
    todo: list[tuple[Path, bool]] = [(root / STAGE_COMMANDS[stage], True)]
    done: dict[Path, bool] = {}
    while todo:
        f, used = todo.pop()
        if not f.is_file() or done.get(f, False) or (f in done and not used):
            continue
        done[f] = used
        for name, name_used in _imported_modules(f, root, with_lazy=used).items():
            m = _module_file(name, root)
            if m is not None:
                todo.append((m, name_used))
    files = set(done)
    for folder in {f.parent for f in done}:
        for data in (*folder.glob("*"), *folder.glob("templates/*")):
            if data.is_file() and data.suffix in DATA_SUFFIXES:
                files.add(data)
    return sorted(str(f.relative_to(root)) for f in files)


def _rel(path: Path, root: Path) -> str:
    try:
        return str(path.resolve().relative_to(root.resolve()))
    except ValueError:
        return str(path.resolve())


def _esc(path: str) -> str:
    """Escape a path for a make rule (spaces, colons, hashes and dollars)."""
    return (path.replace("$", "$$").replace(" ", "\\ ").replace(":", "\\:")
            .replace("#", "\\#"))


class _Writer:
    def __init__(self, project_root: Path) -> None:
        self.root = project_root
        self.lines: list[str] = []
        self.src_vars: dict[str, str] = {}

    def sources(self, stage: str) -> str:
        var = f"SRC_{stage.upper()}"
        if var not in self.src_vars:
            self.src_vars[var] = " ".join(_esc(s) for s in stage_sources(stage, self.root))
        return f"$({var})"

    def rule(self, target: str, deps: Iterable[str], stage: str, command: str) -> None:
        dep_text = " ".join(_esc(d) for d in deps)
        self.lines.append(f"{_esc(target)}: {dep_text} {self.sources(stage)} | $(VENV_STAMP)")
        self.lines.append(f"\t$(RECONFLAB) {command}")
        self.lines.append("")


def _q(arg: str) -> str:
    """Quote a shell argument for a recipe line (make passes the line to /bin/sh)."""
    return "'" + arg.replace("$", "$$").replace("'", "'\\''") + "'"



def campaign_rules(campaign: Campaign, project_root: Path, processed: str = "processed",
                   reports: str = "reports") -> tuple[list[str], list[str]]:
    """Make rules for one campaign; returns (rule lines, the campaign's final targets)."""
    w = _Writer(project_root)
    root = project_root
    man = _rel(campaign.manifest, root)
    mq = _q(man)
    vehicle_files = [_rel(v.params, root) for v in campaign.vehicles.values()]
    outputs = {name: run_outputs(campaign, run, processed) for name, run in campaign.runs.items()}
    summary_deps: list[str] = []
    report_pages: list[str] = []
    rdir = f"{reports}/{campaign.root.name}"
    for name, run in campaign.runs.items():
        o = outputs[name]
        raw = [_rel(f, root) for f in run.files]
        rq = _q(name)
        if run.kind == "thrust":
            w.rule(o["loadcell"], [*raw, man], "ingest",
                   f"ingest-run {mq} {rq} --stream loadcell --out {_q(o['loadcell'])}")
            w.rule(o["loadcell_filtered"], [o["loadcell"], man], "filter",
                   f"filter-run {mq} {rq} --stream loadcell --in {_q(o['loadcell'])} "
                   f"--out {_q(o['loadcell_filtered'])}")
            w.rule(o["fit"], [o["loadcell_filtered"], man], "thrust",
                   f"thrust-run {mq} {rq} --in {_q(o['loadcell_filtered'])} --out {_q(o['fit'])}")
            summary_deps.append(o["fit"])
            page_deps = [o["fit"], o["loadcell_filtered"]]
        else:
            w.rule(o["mocap"], [*raw, man], "ingest",
                   f"ingest-run {mq} {rq} --stream mocap --out {_q(o['mocap'])}")
            w.rule(o["mocap_filtered"], [o["mocap"], man], "filter",
                   f"filter-run {mq} {rq} --stream mocap --in {_q(o['mocap'])} "
                   f"--out {_q(o['mocap_filtered'])}")
            sim_deps = [o["mocap_filtered"], man, _rel(run.scenario, root), *vehicle_files]
            sim_args = f"--measured {_q(o['mocap_filtered'])}"
            if "pwm" in o:
                w.rule(o["pwm"], [*raw, man], "ingest",
                       f"ingest-run {mq} {rq} --stream pwm --out {_q(o['pwm'])}")
                sim_deps.append(o["pwm"])
                sim_args += f" --pwm {_q(o['pwm'])}"
            for thruster, fit_run in sorted(run.thrust_fits.items()):
                fit = outputs[fit_run]["fit"]
                sim_deps.append(fit)
                sim_args += f" --fit {_q(thruster + '=' + fit)}"
            w.rule(o["sim"], sorted(set(sim_deps), key=sim_deps.index), "simulate",
                   f"simulate-run {mq} {rq} {sim_args} --out {_q(o['sim'])}")
            w.rule(o["comparison"], [o["sim"], o["mocap_filtered"], man], "compare",
                   f"compare-run {mq} {rq} --sim {_q(o['sim'])} --measured "
                   f"{_q(o['mocap_filtered'])} --out {_q(o['comparison'])}")
            summary_deps.append(o["comparison"])
            page_deps = [o["comparison"], o["sim"], o["mocap_filtered"]]
        page = f"{rdir}/runs/{run.slug}.html"
        w.rule(page, [*page_deps, man], "report",
               f"report-run {mq} {rq} --processed {_q(processed)} --out {_q(page)}")
        report_pages.append(page)
    summary = f"{processed}/{campaign.root.name}/summary.json"
    w.rule(summary, [*summary_deps, man], "summary",
           f"summarize {mq} --processed {_q(processed)} --out {_q(summary)}")
    index = f"{rdir}/index.html"
    w.rule(index, [summary, man, *vehicle_files], "report",
           f"report-campaign {mq} --processed {_q(processed)} --out {_q(index)}")
    paper = f"{rdir}/paper/MANIFEST.json"
    w.rule(paper, [summary, *summary_deps, man, *vehicle_files], "report",
           f"report-paper {mq} --processed {_q(processed)} --out {_q(paper)}")
    targets = [index, *report_pages, paper]
    head = [f"{var} := {value}" for var, value in sorted(w.src_vars.items())]
    var = f"CAMPAIGN_{campaign.root.name.upper().replace('-', '_')}"
    lines = [
        f"# campaign {campaign.root.name}: {man}",
        *head,
        "",
        f"{var} := {' '.join(_esc(t) for t in targets)}",
        f".PHONY: campaign-{campaign.root.name}",
        f"campaign-{campaign.root.name}: $({var})",
        "",
        *w.lines,
    ]
    return lines, targets


def render_rules(campaigns: Sequence[Campaign], project_root: Path,
                 processed: str = "processed", reports: str = "reports") -> str:
    """The whole generated makefile for the given campaigns."""
    out = [
        "# Generated by `reconflab rules` from the campaign manifests; do not edit.",
        "# Regenerated by make whenever a manifest changes.",
        "",
    ]
    all_targets: list[str] = []
    for campaign in campaigns:
        lines, targets = campaign_rules(campaign, project_root, processed, reports)
        out.extend(lines)
        all_targets.extend(targets)
    out.append(f"CAMPAIGN_TARGETS := {' '.join(_esc(t) for t in all_targets)}")
    out.append("")
    return "\n".join(out)
