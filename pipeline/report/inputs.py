"""Reading what the report shows: processed outputs (comparisons as typed
:class:`~pipeline.compare.result.Comparison`), the module parameters through the model's own
loaders, and the provenance sidecars of every input. The only module of the report that
opens files.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

import model
from model.scenario_files import scenario_files
from pipeline.compare.result import Comparison, read_comparison
from pipeline.core.io import SIDECAR_SUFFIX, read_json, read_table
from pipeline.core.layout import campaign_paths, run_paths
from pipeline.core.manifest import Campaign, Run
from pipeline.core.stages import MEASUREMENT, REPORT, THRUST
from pipeline.core.status import StageStatus, campaign_failures, run_failure
from pipeline.report.joint_loads import Peak, peaks
from pipeline.uncertainty.layout import bands_path


@dataclass(frozen=True)
class RunData:
    """What a run page shows.

    Attributes:
        run: the manifest entry.
        files: role (``comparison``, ``sim``, ...) -> processed file that was read.
        comparison: the run's comparison (hydrostatic and hydrodynamic runs).
        measured: filtered motion-capture pose table.
        sim: simulated pose table.
        fit: thrust_fit.json (thrust runs).
        loadcell: filtered load-cell table (thrust runs).
        quality: quality.json (motion-capture runs).
        raw: the ingested pose table (measurement runs: drawn under the filtered one).
        failure: the status record of the stage that failed, when the run's last build
            failed (then nothing else is read).
        bands: the uncertainty stage's prediction bands of a compared run, when the
            campaign has an [uncertainty] table and they were built.
        identified_sim: the run simulated again with the identified parameters
            (processed/<c>/identify/<run>/sim.parquet), when the campaign was identified.
    """

    run: Run
    files: Mapping[str, Path]
    comparison: Comparison | None = None
    measured: pd.DataFrame | None = None
    sim: pd.DataFrame | None = None
    fit: Mapping[str, Any] | None = None
    loadcell: pd.DataFrame | None = None
    quality: Mapping[str, Any] | None = None
    raw: pd.DataFrame | None = None
    failure: StageStatus | None = None
    bands: pd.DataFrame | None = None
    identified_sim: pd.DataFrame | None = None


@dataclass(frozen=True)
class ParameterSet:
    """Module parameters of one vehicle or of one module of a scenario.

    Attributes:
        name: vehicle name, or module name of a scenario.
        path: the module parameter file.
        params: the module as the model loads it (for scenario modules, with the
            scenario's inline overrides).
    """

    name: str
    path: Path
    params: model.ModuleParams


@dataclass(frozen=True)
class CampaignData:
    """What the campaign page and the paper exports show.

    Attributes:
        campaign: the parsed manifest.
        summary: summary.json.
        summary_path: its path.
        comparisons: run name -> comparison, for the runs that have one.
        fits: thrust run name -> thrust_fit.json.
        vehicles: vehicle name -> its parameter set.
        scenarios: scenario file -> (run names using it, its modules' parameter sets).
        files: every file read (for provenance).
        where: run name -> the comparison or fit file read.
        joint_peaks: motion run name -> peak joint loads of its sim.parquet
            (:func:`pipeline.report.joint_loads.peaks`).
        qualities: motion run name -> its quality.json.
        failures: run name -> the status record of the stage that failed (those runs are
            not read).
        stage_failures: campaign-wide stage (``identify``, ``uncertainty``) -> its failed
            status record.
        vehicle_errors: vehicle name -> the one-line error of its missing or unreadable
            parameter file (shown in the vehicles table; the page is still built).
    """

    campaign: Campaign
    summary: Mapping[str, Any]
    summary_path: Path
    comparisons: Mapping[str, Comparison]
    fits: Mapping[str, Mapping[str, Any]]
    vehicles: Mapping[str, ParameterSet]
    scenarios: Mapping[Path, tuple[tuple[str, ...], tuple[ParameterSet, ...]]]
    files: tuple[Path, ...] = field(default_factory=tuple)
    where: Mapping[str, str] = field(default_factory=dict)
    joint_peaks: Mapping[str, tuple[Peak, ...]] = field(default_factory=dict)
    qualities: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    failures: Mapping[str, StageStatus] = field(default_factory=dict)
    stage_failures: Mapping[str, StageStatus] = field(default_factory=dict)
    vehicle_errors: Mapping[str, str] = field(default_factory=dict)


def run_files(campaign: Campaign, run: Run, processed: str | Path) -> dict[str, Path]:
    """The processed files a run page reads, by role (the report stage's inputs of the
    run's kind in :mod:`pipeline.core.stages`, the make rule's dependencies)."""
    paths = run_paths(campaign, run, processed)
    return {role: Path(paths.need(role)) for role in REPORT.reads[run.kind]}


def load_run(campaign: Campaign, run: Run, processed: str | Path) -> RunData:
    """Read a run's processed outputs; a PipelineError naming the missing file otherwise."""
    files = run_files(campaign, run, processed)
    failure = run_failure(run_paths(campaign, run, processed).outputs())
    if failure is not None:
        return RunData(run, {}, failure=failure)
    if run.kind == MEASUREMENT:
        return RunData(run, files, quality=read_json(files["quality"], "quality"),
                       raw=read_table(files["mocap"]),
                       measured=read_table(files["mocap_filtered"]))
    if run.kind == THRUST:
        return RunData(run, files, fit=read_json(files["fit"], "thrust_fit"),
                       loadcell=read_table(files["loadcell_filtered"]))
    bands = None
    band_file = bands_path(campaign, run, processed)
    if campaign.uncertainty is not None and band_file.exists():
        files = {**files, "bands": band_file}
        bands = read_table(band_file)
    identified = None
    ident_file = Path(campaign_paths(campaign, processed).identify_dir) / run.slug / "sim.parquet"
    if campaign.identify is not None and ident_file.exists():
        files = {**files, "identified_sim": ident_file}
        identified = read_table(ident_file)
    return RunData(run, files, comparison=read_comparison(files["comparison"]),
                   sim=read_table(files["sim"]), measured=read_table(files["mocap_filtered"]),
                   bands=bands, identified_sim=identified)


def scenario_modules(path: Path) -> tuple[ParameterSet, ...]:
    """The module parameter sets of a scenario file, as the model loads them."""
    scenario = model.load_scenario(path)
    files = scenario_files(path).module_files()
    return tuple(ParameterSet(name, files.get(name, path), params)
                 for name, params in scenario.modules.items())


def load_campaign_data(campaign: Campaign, processed: str | Path) -> CampaignData:
    """Read the summary, every run's comparison or fit, and the parameter files."""
    paths = campaign_paths(campaign, processed)
    spath = Path(paths.summary)
    summary = read_json(spath, "summary")
    files: list[Path] = [campaign.manifest, spath]
    where: dict[str, str] = {}
    comparisons: dict[str, Comparison] = {}
    fits: dict[str, Mapping[str, Any]] = {}
    joint_peaks: dict[str, tuple[Peak, ...]] = {}
    qualities: dict[str, Mapping[str, Any]] = {}
    failures: dict[str, StageStatus] = {}
    for run in campaign.runs.values():
        outs = paths.runs[run.name]
        failure = run_failure(outs.outputs())
        if failure is not None:
            failures[run.name] = failure
            continue
        q = Path(outs.quality or "")
        if run.kind == MEASUREMENT or (outs.quality is not None and q.exists()):
            # a model run's data quality is an addition: its comparison is what it shows
            qualities[run.name] = read_json(q, "quality")
            files.append(q)
        if run.kind == THRUST:
            p = Path(outs.need("fit"))
            fits[run.name] = read_json(p, "thrust_fit")
        elif run.kind == MEASUREMENT:
            p = Path(outs.need("quality"))
        else:
            p = Path(outs.need("comparison"))
            comparisons[run.name] = read_comparison(p)
            sim = Path(outs.need("sim"))
            joint_peaks[run.name] = tuple(peaks(read_table(sim), str(sim)))
            files.append(sim)
        files.append(p)
        where[run.name] = str(p)
    vehicles = {}
    vehicle_errors: dict[str, str] = {}
    for v in campaign.vehicles.values():
        # a missing or unreadable parameter file is shown in the vehicles table with its
        # error (the runs naming the vehicle fail on it); the page is still built
        if not v.params.exists():
            vehicle_errors[v.name] = f"{v.params}: file not found"
            continue
        try:
            vehicles[v.name] = ParameterSet(v.name, v.params, model.load_module(v.params))
        except model.ModelError as err:
            vehicle_errors[v.name] = str(err)
            continue
        files.append(v.params)
    scenarios: dict[Path, tuple[tuple[str, ...], tuple[ParameterSet, ...]]] = {}
    for run in campaign.runs.values():
        if run.scenario is None or run.name in failures:
            continue
        if run.scenario in scenarios:
            names, sets = scenarios[run.scenario]
            scenarios[run.scenario] = ((*names, run.name), sets)
        else:
            sets = scenario_modules(run.scenario)
            scenarios[run.scenario] = ((run.name,), sets)
            files.append(run.scenario)
            files.extend(s.path for s in sets if s.path != run.scenario)
    unique = tuple(dict.fromkeys(files))
    return CampaignData(campaign, summary, spath, comparisons, fits, vehicles, scenarios,
                        unique, where, joint_peaks, qualities, failures,
                        campaign_failures(paths), vehicle_errors)


def upstream(path: Path) -> Mapping[str, Any] | None:
    """The provenance sidecar of an input file (``<file>.provenance.json``), if any."""
    side = path.with_name(path.name + SIDECAR_SUFFIX)
    try:
        doc = json.loads(side.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return doc if isinstance(doc, Mapping) else None
