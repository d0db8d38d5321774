"""Generate the per-run make rules from the campaign manifests (``reconflab rules``).

The Makefile includes the generated file (processed/rules.mk). Every output under
processed/<campaign>/<run>/ depends on

- the files its stage reads: the run's raw files or the upstream outputs, and for the
  simulation and the comparison the scenario and every file it names (module parameter
  files and their thrusters' ``fit = ...`` documents: :mod:`model.scenario_files`). A file
  no rule writes (a raw, scenario, parameter or fit file) stands in the rules as its
  content signature, processed/.signatures/<file>.sha256 (:mod:`pipeline.rules.signatures`,
  refreshed by the Makefile as it reads the rules): a touched but unchanged file rebuilds
  nothing;
- the run's settings stamp of that stage, processed/<c>/<run>/.settings/<stage>.json: the
  canonical JSON of exactly the manifest values the stage uses (the campaign defaults it
  inherits included, :data:`RUN_SETTINGS`). :func:`write_stamps` rewrites a stamp only when
  its content changes, so editing one run's entry rebuilds that run only, whatever the mtimes;
- the source of the stage (:func:`stage_sources`).

The campaign pages (summary, index, paper) depend on processed/<c>/.settings/campaign.json,
the whole parsed manifest, and on the vehicle and scenario parameter files they tabulate.

Nothing is skipped silently: every named file gets a rule that fails when the file is missing,
naming the key that names it, except a run's raw files, its scenario, the scenario's module
files and the parameter file of the vehicle it names: the run's stages run and say so
themselves, in one line naming the
file and the key (two lines for one file would repeat it); a manifest that cannot be parsed
gives its campaign one target, ``campaign-NAME``, that fails with the manifest's error. The
rules call the CLI through ``$(RECONFLAB)``.
"""

from __future__ import annotations

import ast
import dataclasses
import json
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from model.scenario_files import scenario_files
from pipeline.core.errors import ManifestError, PipelineError
from pipeline.core.layout import RunPaths, campaign_paths, campaign_stamp, settings_stamp
from pipeline.core.manifest import MANIFEST_NAME, Campaign, Run, load_campaign, run_slug
from pipeline.core.schemas import schema_version
from pipeline.core.settings_table import Written
from pipeline.core.stages import (
    COMPARE,
    FILTER,
    IDENTIFY,
    INGEST,
    MEASUREMENT,
    MOTION_KINDS,
    QUALITY,
    REPORT,
    SENSITIVITY,
    SIMULATE,
    STAGES,
    SUMMARY,
    THRUST,
    THRUST_FIT,
    UNCERTAINTY,
    Stage,
)
from pipeline.rules.signatures import list_path, signature_path

#: The CLI module of each stage (the registry's, pipeline.core.stages); a stage's sources
#: are the project modules it imports, followed transitively (imports inside functions
#: included), plus its package data.
STAGE_COMMANDS: dict[str, str] = {s.name: s.module for s in STAGES}
#: Other stages' CLI modules are not followed: a stage may borrow a helper from one, but it
#: does not run that module's subcommands (which import their own stage).
COMMANDS_PACKAGE = "pipeline.commands"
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
    every project module reachable through imports (other CLI modules excepted), and the
    data files beside them."""
    root = project_root
    todo: list[tuple[Path, bool]] = [(root / STAGE_COMMANDS[stage], True)]
    done: dict[Path, bool] = {}
    while todo:
        f, used = todo.pop()
        if not f.is_file() or done.get(f, False) or (f in done and not used):
            continue
        done[f] = used
        for name, name_used in _imported_modules(f, root, with_lazy=used).items():
            if name == COMMANDS_PACKAGE or name.startswith(COMMANDS_PACKAGE + "."):
                continue
            m = _module_file(name, root)
            if m is not None:
                todo.append((m, name_used))
    files = set(done)
    for folder in {f.parent for f in done}:
        for data in (*folder.glob("*"), *folder.glob("templates/*")):
            if data.is_file() and data.suffix in DATA_SUFFIXES:
                files.add(data)
    return sorted(str(f.relative_to(root)) for f in files)


#: The manifest values (fields of :class:`~pipeline.core.manifest.Run`, campaign defaults
#: merged in) that each stage of a run uses: its settings stamp holds exactly these, plus the
#: run's name (None: the run's whole entry). The stages in :data:`NAMES_CAMPAIGN` write the
#: campaign's name into their output, so their stamps hold it too; a run page also shows the
#: names of the runs before and after it.
RUN_SETTINGS: dict[str, tuple[str, ...] | None] = {
    f"{INGEST.name}-mocap": ("kind", "files", "bodies", "time_source", "csv", "format"),
    f"{INGEST.name}-pwm": ("kind", "files", "bodies", "time_source", "pwm_topic", "pwm_channels"),
    f"{INGEST.name}-loadcell": ("kind", "files", "loadcell", "pwm_schedule"),
    FILTER.name: ("kind", "filter"),
    QUALITY.name: ("bodies",),
    THRUST_FIT.name: ("kind", "vehicle", "loadcell", "pwm_schedule", "filter", "fit"),
    SIMULATE.name: ("kind", "scenario", "bodies", "release_time_s", "onset_time_s", "thrust_fits"),
    COMPARE.name: ("kind", "scenario", "bodies", "release_time_s", "onset_time_s"),
    REPORT.name: None,
}
NAMES_CAMPAIGN = (SIMULATE.name, COMPARE.name, REPORT.name)


def _rel(path: Path, root: Path) -> str:
    try:
        return str(path.resolve().relative_to(root.resolve()))
    except ValueError:
        return str(path.resolve())


def _safe_folder(name: str) -> str:
    """``name`` when it is a make- and URL-safe campaign folder name, else a safe spelling."""
    if re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9_.-]*", name):
        return name
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name).strip("_.-") or "campaign"


def _esc(path: str) -> str:
    """Escape a path for a make rule (spaces, colons, hashes and dollars)."""
    return (path.replace("$", "$$").replace(" ", "\\ ").replace(":", "\\:")
            .replace("#", "\\#"))


def _q(arg: str) -> str:
    """Quote a shell argument for a recipe line (make passes the line to /bin/sh)."""
    return "'" + arg.replace("$", "$$").replace("'", "'\\''") + "'"


def _fail(message: str) -> str:
    """A shell command printing ``message`` (one line) on stderr and failing with status 2."""
    return f"printf '%s\\n' {_q(' '.join(message.split()))} >&2; exit 2"


# --- settings stamps ----------------------------------------------------------------------


def _plain(value: Any, root: Path) -> Any:
    """Manifest values as JSON values (paths relative to the project root); settings parsed
    from a table of their own are the table as written (:class:`Written`)."""
    if isinstance(value, Written):
        return _plain(value.table, root)
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: _plain(_stamped(value, f), root) for f in dataclasses.fields(value)}
    if isinstance(value, Path):
        return _rel(value, root)
    if isinstance(value, Mapping):
        return {str(k): _plain(v, root) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v, root) for v in value]
    return value


def _stamped(value: Any, f: dataclasses.Field[Any]) -> Any:
    """A field's value in a stamp: a section the manifest does not have is stamped as its
    field says (``metadata["stamped_absent"]``), else as it is."""
    got = getattr(value, f.name)
    return f.metadata["stamped_absent"] if got is None and "stamped_absent" in f.metadata else got


def _canonical(doc: Mapping[str, Any]) -> str:
    # Key order is the manifest's (the order of bodies or thrusters is meaningful).
    stamp = {"schema_version": schema_version("settings"), **doc}
    return json.dumps(stamp, indent=1, ensure_ascii=False) + "\n"


def run_settings(campaign: Campaign, run: Run, stage: str, root: Path) -> str:
    """The settings stamp content of one stage of a run (:data:`RUN_SETTINGS`)."""
    fields = RUN_SETTINGS[stage]
    doc: dict[str, Any] = {"run": run.name}
    if fields is None:
        doc["entry"] = _plain(run, root)
    else:
        own = {f.name: f for f in dataclasses.fields(run)}
        doc.update({k: _plain(_stamped(run, own[k]), root) for k in fields})
    if stage.split("-")[0] in NAMES_CAMPAIGN:
        doc["campaign"] = campaign.name
    if stage == REPORT.name:
        names = list(campaign.runs)
        i = names.index(run.name)
        doc["previous"] = names[i - 1] if i > 0 else None
        doc["next"] = names[i + 1] if i + 1 < len(names) else None
    return _canonical(doc)


def write_stamps(stamps: Mapping[str, str]) -> list[str]:
    """Write each settings stamp whose file does not hold its content yet, atomically;
    returns the stamps written (an unchanged stamp keeps its mtime)."""
    from pipeline.core.io import atomic_open

    written = []
    for path, text in stamps.items():
        p = Path(path)
        try:
            if p.read_text(encoding="utf-8") == text:
                continue
        except (OSError, UnicodeDecodeError):
            pass
        with atomic_open(p) as fh:
            fh.write(text)
        written.append(path)
    return written


# --- the rules ----------------------------------------------------------------------------


@dataclass(frozen=True)
class _Rule:
    """One stage rule, rendered once every target is known (a prerequisite that no rule
    writes becomes its content signature)."""

    target: str
    deps: tuple[str, ...]
    stage: Stage
    command: str


@dataclass(frozen=True)
class Rules:
    """What ``reconflab rules`` writes.

    Attributes:
        text: the makefile (processed/rules.mk).
        stamps: settings stamp path -> its content (:func:`write_stamps`).
    """

    text: str
    stamps: Mapping[str, str]


class _Generator:
    def __init__(self, project_root: Path, processed: str, reports: str,
                 keep_going: bool = True) -> None:
        self.root = project_root
        self.keep_going = keep_going
        self.processed = processed
        self.reports = reports
        self.lines: list[str | _Rule] = []
        self.src_vars: dict[str, str] = {}
        self.targets: set[str] = set()
        self.named: dict[str, str] = {}  # file -> "named by KEY in FILE" (its first naming)
        # ... those the stage reading them reports itself when missing, in the same line
        self.stage_reported: set[str] = set()
        self.inputs: set[str] = set()  # scenario and module files the rules were made from
        self.absent: set[str] = set()  # ... those of them that were missing
        self.stamps: dict[str, str] = {}
        self.campaign_targets: list[str] = []
        self._scenarios: dict[Path, list[str]] = {}

    def rel(self, path: Path) -> str:
        return _rel(path, self.root)

    def sources(self, stage: str) -> str:
        var = f"SRC_{stage.upper()}"
        if var not in self.src_vars:
            self.src_vars[var] = " ".join(_esc(s) for s in stage_sources(stage, self.root))
        return f"$({var})"

    def rule(self, target: str, deps: Iterable[str], stage: Stage, command: str) -> None:
        """A rule calling the CLI: ``command`` is one of the stage's subcommands and its
        arguments. The recorded stages (a run's own and the campaign-wide identify and
        uncertainty, :data:`pipeline.core.stages.RECORDED`) do not stop make when they fail:
        their status record says so, the campaign pages show it and ``reconflab status``
        (make's last step) fails."""
        if command.split(" ", 1)[0] not in stage.commands:
            raise ValueError(f"{command!r} is not a command of the {stage.name} stage")
        self.targets.add(target)
        self.lines.append(_Rule(target, tuple(dict.fromkeys(deps)), stage, command))

    def signed(self) -> list[str]:
        """The files named by manifests and scenarios that no rule writes, sorted."""
        return sorted(f for f in self.named if f not in self.targets)

    def dep(self, path: str) -> str:
        """A prerequisite as the rules name it: a signed file by its signature."""
        if path in self.named and path not in self.targets:
            return signature_path(self.processed, path)
        return path

    def rendered(self) -> list[str]:
        """The rule lines, prerequisites resolved."""
        out: list[str] = []
        for item in self.lines:
            if isinstance(item, str):
                out.append(item)
                continue
            ignore = "-" if item.stage.recorded else ""
            out += [f"{_esc(item.target)}: {' '.join(_esc(self.dep(d)) for d in item.deps)} "
                    f"{self.sources(item.stage.name)} | $(VENV_STAMP)",
                    f"\t{ignore}$(RECONFLAB) {item.command}", ""]
        return out

    def name(self, path: Path, key: str, source: Path) -> str:
        rel = self.rel(path)
        self.named.setdefault(rel, f"named by {key} in {self.rel(source)}")
        return rel

    def stamp(self, path: str, text: str) -> str:
        self.stamps[path] = text
        return path

    def scenario(self, scenario: Path) -> list[str]:
        """The scenario's named files (relative), registering their rules once."""
        if scenario not in self._scenarios:
            files = scenario_files(scenario)
            for f in files.tomls:
                (self.inputs if f.exists() else self.absent).add(self.rel(f))
            self._scenarios[scenario] = [self.name(n.path, n.key, n.source)
                                         for n in files.references]
            # the simulation names a missing module file with its key itself
            self.stage_reported.update(self.rel(n.path) for n in files.references
                                       if n.is_params)
        return self._scenarios[scenario]

    def broken(self, manifest: Path, err: PipelineError) -> None:
        """A manifest that cannot be parsed: one failing target for its campaign."""
        target = f"campaign-{run_slug(manifest.parent.name)}"  # make-safe, distinct
        where = self.rel(Path(err.path)) if err.path else self.rel(manifest)
        self.lines += [f"# campaign {manifest.parent.name}: {self.rel(manifest)} (cannot be read)",
                       f".PHONY: {_esc(target)}", f"{_esc(target)}:",
                       f"\t@{_fail(f'error: {where}: {err.message}')}", ""]
        self.campaign_targets.append(target)

    def campaign(self, manifest: Path) -> None:
        missing: dict[Path, str] = {}
        try:
            folder = manifest.parent.name
            if _safe_folder(folder) != folder:  # make's lists split at spaces
                raise ManifestError(manifest.parent, "a campaign folder's name must be made of "
                                    "letters, digits, '_', '.' and '-' (it names make targets "
                                    f"and URLs); rename it, e.g. to {_safe_folder(folder)}")
            campaign = load_campaign(manifest, missing if self.keep_going else None)
        except PipelineError as err:
            if not self.keep_going:
                raise
            self.broken(manifest, err)
            return
        for path, key in missing.items():
            self.name(path, key, campaign.manifest)
        self.campaign_rules(campaign)

    def campaign_rules(self, campaign: Campaign) -> None:
        root, processed, rdir = self.root, self.processed, f"{self.reports}/{campaign.root.name}"
        start = len(self.lines)
        mq = _q(self.rel(campaign.manifest))
        man = self.rel(campaign.manifest)
        paths = campaign_paths(campaign, processed)
        outputs = paths.runs
        vehicle_files = [self.name(v.params, f"vehicles.{v.name}.params", campaign.manifest)
                         for v in campaign.vehicles.values()]
        parameter_files: list[str] = []  # what the campaign page's parameter tables read
        summary_deps: list[str] = []
        paper_deps: list[str] = []
        sims: list[str] = []  # the campaign page's joint design loads read them
        report_pages: list[str] = []
        # the compared runs' pages and the campaign page draw the uncertainty bands
        bands = [paths.uncertainty] if campaign.uncertainty is not None else []
        qualities: list[str] = []  # the campaign page's data-quality table reads them
        # a motion run's page draws its identified simulation when there is one: after the
        # identification, or its bytes would depend on the order make -j ran them in
        identification = self.identification(campaign)
        for name, run in campaign.runs.items():
            o = outputs[name]
            raw = [self.name(f, f"runs.{name}.files", campaign.manifest) for f in run.files]
            # every stage of the run reads its manifest entry first and fails on a missing
            # file of it, or of the vehicle it names, in one line with the key
            self.stage_reported.update(raw)
            vehicle = None if run.vehicle is None else campaign.vehicles.get(run.vehicle)
            if vehicle is not None:
                self.stage_reported.add(self.rel(vehicle.params))
            rq = _q(name)

            def stamp(stage: Stage, stream: str = "", run: Run = run) -> str:
                which = f"{stage.name}-{stream}" if stream else stage.name
                return self.stamp(settings_stamp(campaign, run, which, processed),
                                  run_settings(campaign, run, which, root))

            if run.kind == THRUST:
                loadcell, filtered, fit = (o.need("loadcell"), o.need("loadcell_filtered"),
                                           o.need("fit"))
                self.rule(loadcell, [*raw, stamp(INGEST, "loadcell")], INGEST,
                          f"{INGEST.command} {mq} {rq} --stream loadcell --out {_q(loadcell)}")
                self.rule(filtered, [loadcell, stamp(FILTER)], FILTER,
                          f"{FILTER.command} {mq} {rq} --stream loadcell --in {_q(loadcell)} "
                          f"--out {_q(filtered)}")
                # the fit is checked against its vehicle's weight (the file's mass)
                weighed = ([self.name(vehicle.params, f"vehicles.{run.vehicle}.params",
                                      campaign.manifest)]
                           if vehicle is not None else [])
                self.rule(fit, [filtered, stamp(THRUST_FIT), *weighed], THRUST_FIT,
                          f"{THRUST_FIT.command} {mq} {rq} --in {_q(filtered)} "
                          f"--out {_q(fit)}")
                summary_deps.append(fit)
                page_deps = self.page_inputs(run, o)
            else:
                mocap, filtered, quality = (o.need("mocap"), o.need("mocap_filtered"),
                                            o.need("quality"))
                self.rule(mocap, [*raw, stamp(INGEST, "mocap")], INGEST,
                          f"{INGEST.command} {mq} {rq} --stream mocap --out {_q(mocap)}")
                self.rule(filtered, [mocap, stamp(FILTER)], FILTER,
                          f"{FILTER.command} {mq} {rq} --stream mocap --in {_q(mocap)} "
                          f"--out {_q(filtered)}")
                self.rule(quality, [mocap, filtered, stamp(QUALITY)], QUALITY,
                          f"{QUALITY.command} {mq} {rq} --raw {_q(mocap)} "
                          f"--filtered {_q(filtered)} --out {_q(quality)}")
                qualities.append(quality)
                if run.kind == MEASUREMENT:
                    summary_deps.append(quality)
                    page_deps = self.page_inputs(run, o)
                    page = f"{rdir}/runs/{run.slug}.html"
                    self.rule(page, [*page_deps, stamp(REPORT)], REPORT,
                              f"{REPORT.command} {mq} {rq} --processed {_q(processed)} "
                              f"--out {_q(page)}")
                    report_pages.append(page)
                    continue
                scenario: list[str] = []
                if run.scenario is not None:
                    scenario = [self.name(run.scenario, f"runs.{name}.scenario",
                                          campaign.manifest), *self.scenario(run.scenario)]
                    self.stage_reported.add(scenario[0])
                    parameter_files += [scenario[0], *(
                        f for f in scenario[1:] if f.endswith(".toml"))]
                sim, comparison = o.need("sim"), o.need("comparison")
                sim_deps = [filtered, stamp(SIMULATE), *scenario]
                sim_args = f"--measured {_q(filtered)}"
                if o.pwm is not None:
                    self.rule(o.pwm, [*raw, stamp(INGEST, "pwm")], INGEST,
                              f"{INGEST.command} {mq} {rq} --stream pwm --out {_q(o.pwm)}")
                    sim_deps.append(o.pwm)
                    sim_args += f" --pwm {_q(o.pwm)}"
                for thruster, fit_run in sorted(run.thrust_fits.items()):
                    fit = outputs[fit_run].need("fit")
                    sim_deps.append(fit)
                    sim_args += f" --fit {_q(thruster + '=' + fit)}"
                self.rule(sim, sim_deps, SIMULATE,
                          f"{SIMULATE.command} {mq} {rq} {sim_args} --out {_q(sim)}")
                self.rule(comparison, [sim, filtered, stamp(COMPARE), *scenario], COMPARE,
                          f"{COMPARE.command} {mq} {rq} --sim {_q(sim)} --measured "
                          f"{_q(filtered)} --out {_q(comparison)}")
                summary_deps.append(comparison)
                page_deps = self.page_inputs(run, o)
                paper_deps += page_deps
                page_deps = [*page_deps, *bands, *identification]
                sims.append(sim)
            page = f"{rdir}/runs/{run.slug}.html"
            self.rule(page, [*page_deps, stamp(REPORT)], REPORT,
                      f"{REPORT.command} {mq} {rq} --processed {_q(processed)} "
                      f"--out {_q(page)}")
            report_pages.append(page)
        whole = self.stamp(campaign_stamp(campaign, processed),
                           _canonical(_plain(campaign, root)))
        # --- identify: after the comparisons, from every motion run's inputs (identify_rule)
        identified = self.identify_rule(campaign, outputs, vehicle_files, parameter_files)
        pages = [whole, *vehicle_files, *dict.fromkeys(parameter_files)]
        summary = paths.summary
        self.rule(summary, [*summary_deps, whole], SUMMARY,
                  f"{SUMMARY.command} {mq} --processed {_q(processed)} --out {_q(summary)}")
        index = f"{rdir}/index.html"
        if identified:  # --- identify: its page, linked from the campaign page
            ipage = f"{rdir}/identify.html"
            # a generated campaign's truth, shown beside the estimates: the page's alone
            truth = ([self.name(campaign.truth, "truth", campaign.manifest)]
                     if campaign.truth is not None else [])
            self.rule(ipage, [*identified, *truth], REPORT,
                      f"report-identify {mq} --processed {_q(processed)} --out {_q(ipage)}")
            identified = [*identified, ipage]
        self.rule(index, [summary, *paper_deps, *bands, *qualities, *pages, *identified[:1]],
                  REPORT,
                  f"report-campaign {mq} --processed {_q(processed)} --out {_q(index)}")
        paper = f"{rdir}/paper/MANIFEST.json"
        self.rule(paper, [summary, *summary_deps, *paper_deps, *pages, *identified[:1], *bands],
                  REPORT,
                  f"report-paper {mq} --processed {_q(processed)} --out {_q(paper)}")
        targets = [index, *report_pages, paper, *identified]
        # uncertainty: the campaign's sweep, when the manifest has an [uncertainty] table
        if campaign.uncertainty is not None:
            unc = paths.uncertainty
            settings = self.stamp(f"{processed}/{campaign.root.name}/.settings/uncertainty.json",
                                  _canonical(_plain(campaign.uncertainty, root)))
            # the sweep rebuilds each motion run from its processed files (its PWM table too)
            swept = [p for run in campaign.runs.values()
                     for role in UNCERTAINTY.reads.get(run.kind, ())
                     if (p := getattr(outputs[run.name], role)) is not None]
            self.rule(unc, [settings, *dict.fromkeys([*summary_deps, *paper_deps, *swept]),
                            *dict.fromkeys(parameter_files), *identified[:1]], UNCERTAINTY,
                      f"{UNCERTAINTY.command} {mq} --processed {_q(processed)} --out {_q(unc)}")
            sens = f"{rdir}/sensitivity.html"
            self.rule(sens, [unc], SENSITIVITY,
                      f"{SENSITIVITY.command} {mq} --processed {_q(processed)} --out {_q(sens)}")
            targets.append(sens)
        # one variable per folder: twin-lab and twin_lab must not share one
        var = "CAMPAIGN_" + re.sub(r"[^A-Za-z0-9]", lambda m: "__" if m.group() == "_"
                                   else f"_{ord(m.group()):x}_", campaign.root.name)
        phony = f"campaign-{campaign.root.name}"
        self.lines[start:start] = [
            f"# campaign {campaign.root.name}: {man}",
            f"{var} := {' '.join(_esc(t) for t in targets)}",
            f".PHONY: {_esc(phony)}",
            f"{_esc(phony)}: $({var})",
            f"\t@echo {_q('report: ' + index)}",
            f"\t@$(call check_status,{mq})",
            "",
        ]
        self.campaign_targets.extend(targets)

    def identification(self, campaign: Campaign) -> list[str]:
        """The identification document, [] when there is none (no motion runs or no
        [identify] table in the manifest: identification is asked for by the table)."""
        if campaign.identify is None or not any(
                r.kind in MOTION_KINDS for r in campaign.runs.values()):
            return []
        return [campaign_paths(campaign, self.processed).identification]

    def page_inputs(self, run: Run, o: RunPaths) -> list[str]:
        """The run's files its page reads (the report stage's inputs of the run's kind)."""
        return [o.need(role) for role in REPORT.reads[run.kind]]

    def identify_rule(self, campaign: Campaign, outputs: Mapping[str, RunPaths],
                      vehicle_files: list[str], parameter_files: list[str]) -> list[str]:
        """The identification's rule (none without motion runs or without an [identify]
        table in the manifest): it reads every motion
        run's filtered poses, PWM table, thrust fits, simulation and comparison, the
        vehicle and scenario files, and its settings stamp (the [identify] table and the
        runs' kinds)."""
        motion = [r for r in campaign.runs.values() if r.kind in MOTION_KINDS]
        if not self.identification(campaign):
            return []
        deps: list[str] = []
        for run in motion:
            o = outputs[run.name]
            deps += [p for role in IDENTIFY.reads[run.kind] if (p := getattr(o, role)) is not None]
            deps += [outputs[f].need("fit") for _, f in sorted(run.thrust_fits.items())]
        settings = {"campaign": campaign.name, "identify": _plain(campaign.identify, self.root),
                    "runs": {r.name: r.kind for r in motion}}
        stamp = self.stamp(f"{self.processed}/{campaign.root.name}/.settings/identify.json",
                           _canonical(settings))
        target = self.identification(campaign)[0]
        self.rule(target, [*deps, stamp, *vehicle_files, *dict.fromkeys(parameter_files)],
                  IDENTIFY, f"{IDENTIFY.command} {_q(self.rel(campaign.manifest))} --processed "
                  f"{_q(self.processed)} --out {_q(target)}")
        return [target]

    def render(self) -> str:
        named = []
        signed = self.signed()  # not e.g. a fit document that a thrust run writes
        for path in signed:
            sig = signature_path(self.processed, path)
            if path in self.stage_reported:
                # no recipe: missing, it counts as remade, so that its stage runs and says
                # so in one line (the file, the key, the manifest), recorded for the pages
                named.append(f"{_esc(path)}:")
            else:
                fail = _fail(f"error: {path}: file not found ({self.named[path]})")
                named += [f"{_esc(path)}:", f"\t-@test -e {_q(path)} || {{ {fail}; }}"]
            named += [f"{_esc(sig)}: | {_esc(path)}",
                      f"\t@$(SIGN) {_q(self.processed)} {_q(path)}"]
        self.stamps[list_path(self.processed)] = "".join(f"{f}\n" for f in signed)
        rules_deps = [self.dep(f) for f in sorted(self.inputs)]
        lines = self.rendered()
        out = [
            "# Generated by `reconflab rules` from the campaign manifests; do not edit.",
            "# The Makefile regenerates it when the manifests, the scenario and module files",
            "# below or the sources change (reconflab's make section in README.md).",
            "",
            *(f"{var} := {value}" for var, value in sorted(self.src_vars.items())),
            "",
            *lines,
            "# Every file the manifests and scenarios name: a missing one fails its targets;",
            "# its signature (the Makefile refreshes them as it reads these rules) is what",
            "# its consumers depend on.",
            *named,
            "",
            "# What the Makefile checks to know these rules are current.",
            f"RULES_INPUTS := {' '.join(_esc(f) for f in sorted(self.inputs))}",
            f"RULES_INPUT_DEPS := {' '.join(_esc(f) for f in rules_deps)}",
            f"RULES_ABSENT := {' '.join(_esc(f) for f in sorted(self.absent))}",
            f"SETTINGS_STAMPS := {' '.join(_esc(f) for f in sorted(self.stamps))}",
            "$(SETTINGS_STAMPS):",
            "",
            f"CAMPAIGN_TARGETS := {' '.join(_esc(t) for t in self.campaign_targets)}",
            "",
        ]
        return "\n".join(out)


def render_rules(manifests: Iterable[Path], project_root: Path, processed: str = "processed",
                 reports: str = "reports", keep_going: bool = False) -> Rules:
    """The rules and settings stamps of the given manifests.

    Args:
        keep_going: rules even for broken campaigns (what the Makefile asks for): a manifest
            that cannot be parsed gets a failing ``campaign-NAME`` target, a missing raw file
            or scenario a failing rule. Otherwise a broken manifest is a ManifestError.
    """
    g = _Generator(project_root, processed, reports, keep_going)
    for m in manifests:
        g.campaign(Path(m))
    return Rules(g.render(), dict(sorted(g.stamps.items())))


def campaign_rules(campaign: Campaign, project_root: Path, processed: str = "processed",
                   reports: str = "reports") -> tuple[list[str], list[str]]:
    """The rule lines of one parsed campaign (without the rules of the files it names) and
    its final targets (the pages)."""
    g = _Generator(project_root, processed, reports)
    g.campaign_rules(campaign)
    return g.rendered(), g.campaign_targets


def campaign_manifests(raw: Path) -> list[Path]:
    """raw/<campaign>/campaign.toml of every campaign folder, sorted."""
    return sorted(raw.glob(f"*/{MANIFEST_NAME}"))
