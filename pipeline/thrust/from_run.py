"""``reconflab thrust-run``'s stage: a campaign's thrust run, from its filtered load-cell
table to its thrust fit, with the settings of the run's ``[fit]``, ``[loadcell]`` and
``[filter]`` in the manifest.

An error in what the table holds is put on the run's raw log (the file the user can
open); an error in a setting names the manifest key or the option that set it.
"""

from __future__ import annotations

import tomllib
from collections.abc import Mapping
from dataclasses import replace
from pathlib import Path
from typing import Any

from pipeline.core.errors import Origin, ThrustFitError, located
from pipeline.core.forceunits import unit_note
from pipeline.core.io import read_table, sha256_file
from pipeline.core.manifest import Campaign, Run, load_run_campaign
from pipeline.core.stages import THRUST
from pipeline.thrust.calibrate import fit_series, with_checks
from pipeline.thrust.document import fit_document
from pipeline.thrust.output import FitOutput, fit_output
from pipeline.thrust.series import series_from_table, step_settle_s
from pipeline.thrust.settings import with_overrides


def run_origins(campaign: Campaign, run: Run, neutral_given: bool) -> dict[str, Origin]:
    """The manifest origins of the run's fit settings, by the stage's parameter names
    (FitOptions, PlateauSettings); the neutral's only when not ``neutral_given``."""
    fit = campaign.origins(run.name, "fit")
    out = dict(fit)
    for param, setting in (("min_duration_s", "min_dwell_s"), ("trim_start_s", "trim_s"),
                           ("trim_end_s", "trim_s")):
        if setting in fit:
            out[param] = fit[setting]
    loadcell = campaign.origins(run.name, "loadcell")
    if not neutral_given and "neutral_pwm_us" in loadcell:
        out["neutral_pwm_us"] = loadcell["neutral_pwm_us"]
    if not neutral_given and "neutral_command" in loadcell:
        out["neutral_pwm_us"] = loadcell["neutral_command"]
    filt = campaign.origins(run.name, "filter")
    if "mean_window_s" in filt:
        out["mean_window_s"] = filt["mean_window_s"]
    return out


def vehicle_mass_kg(campaign: Campaign, vehicle: str | None
                    ) -> tuple[float | None, Path | None, str | None]:
    """(mass kg, the file it was read from, why there is none) of a thrust run's vehicle:
    its parameter file's ``mass``, read alone so that a file written only to name the
    vehicle serves; the plausibility check against the vehicle's weight needs nothing else."""
    v = campaign.vehicles.get(vehicle) if vehicle else None
    if v is None:
        return None, None, None
    skip = "the fit is not checked against the vehicle's weight"
    try:
        mass = tomllib.loads(Path(v.params).read_text(encoding="utf-8")).get("mass")
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
        return None, None, f"vehicle {vehicle!r}: {v.params} is not readable TOML; {skip}"
    if isinstance(mass, bool) or not isinstance(mass, (int, float)) or not mass > 0:
        return None, Path(v.params), (f"vehicle {vehicle!r}: {v.params} states no positive "
                                      f"mass; {skip}")
    return float(mass), Path(v.params), None


def fit_run(manifest: Path, run_name: str, table: Path, given: Mapping[str, Any],
            options: Mapping[str, Origin], neutral: float | None = None,
            vehicle: str | None = None) -> FitOutput:
    """The thrust fit of run ``run_name`` from its filtered load-cell ``table``.

    Args:
        given: fit settings set by the caller (ThrustFitSettings field -> value), over the
            run's ``[fit]``.
        options: where each of those came from (the command's options), by parameter name.
        neutral: the neutral command (None: the run's ``[loadcell]``).
        vehicle: the vehicle recorded (None: the run's).
    """
    campaign, run = load_run_campaign(manifest, run_name)
    if run.kind != THRUST:
        raise ThrustFitError(campaign.manifest, f"run {run.name!r} is a {run.kind} run, not a "
                                                f"thrust run")
    try:
        with located(table, {**run_origins(campaign, run, neutral is not None), **options}):
            return _fit(campaign, run, table, given, neutral, vehicle)
    except ThrustFitError as err:  # what the log holds: blame the raw log
        logs = [f for f in run.files if f.suffix.lower() == ".csv"] or list(run.files)
        if err.path != str(table) or err.key is not None or not logs:
            raise
        raise err.at(logs[0], f"{err.message} (fitted from {table}, named by "
                              f"runs.{run.name}.files)") from err


def _fit(campaign: Campaign, run: Run, table: Path, given: Mapping[str, Any],
         neutral_given: float | None, vehicle_given: str | None) -> FitOutput:
    source = str(table)
    df = read_table(table)
    command = run.loadcell.command
    neutral = neutral_given if neutral_given is not None else run.loadcell.neutral
    series = series_from_table(df, source=source, neutral_pwm_us=neutral, schedule=run.pwm_schedule,
                               command=command)
    if series.settle_s == 0.0:  # no filter report in the table: the run's filter settings
        f = run.filter
        window = max(1, round(f.mean_window_s * series.sample_rate_hz))
        series = replace(series, settle_s=step_settle_s(
            series.sample_rate_hz, f.loadcell_cutoff_hz, f.order, window))
    fit = with_overrides(run.fit, given)
    if ("pwm_tolerance_us" not in given and command.unit != "us"
            and "pwm_tolerance_us" not in campaign.origins(run.name, "fit")):
        fit = replace(fit, pwm_tolerance_us=command.tolerance)
    result = fit_series(series, fit, neutral, source, command.symbol)
    meta = series.metadata or {}
    extra = {"input_kind": "filtered",
             "loadcell": {k: meta.get(k) for k in ("rating_kg", "resolution_n", "neutral_pwm",
                                                   "units") if k in meta},
             "command": command.as_dict(neutral)}
    notes = list(series.notes)
    if "units" not in campaign.origins(run.name, "loadcell"):
        notes += [n for n in (unit_note(run.loadcell.cells, run.loadcell.units,
                                        f"runs.{run.name}.loadcell.units or loadcell.units"),)
                  if n]
    vehicle = vehicle_given or run.vehicle
    mass, vehicle_file, why = vehicle_mass_kg(campaign, vehicle)
    if why:
        notes.append(why)
    doc = fit_document(result.calibration, plateaus=result.plateaus, run=run.name,
                       vehicle=vehicle, source=source, source_sha256=sha256_file(table),
                       notes=tuple(notes), extra=with_checks(extra, result.checks))
    inputs = [source, str(campaign.manifest), *([str(vehicle_file)] if vehicle_file else [])]
    return fit_output(doc, inputs, {"run": run.name, **result.parameters}, mass)
