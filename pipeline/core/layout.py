"""The processed layout: where each stage writes a run's outputs below ``processed/``, and
where ``reconflab rules`` keeps the settings stamps the make rules depend on.

Paths are strings spelled from the processed folder as it was given (``processed/demo/..``
for ``processed``), the way the make rules name their targets.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields
from pathlib import Path

from pipeline.core.manifest import Campaign, Run
from pipeline.core.stages import HYDRODYNAMIC, MEASUREMENT, THRUST


@dataclass(frozen=True)
class RunPaths:
    """The processed files of one run, ``processed/<campaign>/<run>/``; a file the run's
    kind does not have is None. The fields are in flow order (a run's failure is the first
    of its outputs whose last attempt failed).

    Attributes:
        folder: ``processed/<campaign>/<run slug>``.
        mocap: mocap.parquet, the ingested pose table (motion-capture runs).
        mocap_filtered: mocap_filtered.parquet (motion-capture runs).
        quality: quality.json, the data quality (motion-capture runs).
        pwm: pwm.parquet, the logged thruster commands (hydrodynamic runs with a
            ``pwm_topic``).
        sim: sim.parquet, the run-matched simulation (hydrostatic, hydrodynamic).
        comparison: comparison.json (hydrostatic, hydrodynamic).
        loadcell: loadcell.parquet, the ingested load-cell log (thrust runs).
        loadcell_filtered: loadcell_filtered.parquet (thrust runs).
        fit: thrust_fit.json (thrust runs).
    """

    folder: str
    mocap: str | None = None
    mocap_filtered: str | None = None
    quality: str | None = None
    pwm: str | None = None
    sim: str | None = None
    comparison: str | None = None
    loadcell: str | None = None
    loadcell_filtered: str | None = None
    fit: str | None = None

    def roles(self) -> dict[str, str]:
        """Role (a field's name) -> file, for the files the run has, in flow order."""
        return {f.name: v for f in fields(self) if f.name != "folder"
                and (v := getattr(self, f.name)) is not None}

    def outputs(self) -> tuple[str, ...]:
        """The run's files, in flow order."""
        return tuple(self.roles().values())

    def need(self, role: str) -> str:
        """The file of ``role`` (a field's name), which the run's kind has."""
        value = getattr(self, role)
        if not isinstance(value, str):
            raise ValueError(f"a run of this kind has no {role} file")
        return value


def run_paths(campaign: Campaign, run: Run, processed: str | Path) -> RunPaths:
    """The processed files of a run."""
    d = f"{processed}/{campaign.root.name}/{run.slug}"
    if run.kind == THRUST:
        return RunPaths(d, loadcell=f"{d}/loadcell.parquet",
                        loadcell_filtered=f"{d}/loadcell_filtered.parquet",
                        fit=f"{d}/thrust_fit.json")
    tracked = RunPaths(d, mocap=f"{d}/mocap.parquet",
                       mocap_filtered=f"{d}/mocap_filtered.parquet", quality=f"{d}/quality.json")
    if run.kind == MEASUREMENT:
        return tracked
    pwm = f"{d}/pwm.parquet" if run.kind == HYDRODYNAMIC and run.pwm_topic else None
    return RunPaths(d, tracked.mocap, tracked.mocap_filtered, tracked.quality, pwm=pwm,
                    sim=f"{d}/sim.parquet", comparison=f"{d}/comparison.json")


@dataclass(frozen=True)
class CampaignPaths:
    """The processed files of a campaign, ``processed/<campaign>/``.

    Attributes:
        folder: ``processed/<campaign>``.
        summary: summary.json, the campaign summary.
        identification: identify/identification.json (written when the manifest has an
            ``[identify]`` table and motion runs).
        identify_dir: identify/, the identification's vehicle files and resimulated runs.
        uncertainty: uncertainty/uncertainty.json (written when the manifest has an
            ``[uncertainty]`` table).
        runs: run name -> its files, in the manifest's order.
    """

    folder: str
    summary: str
    identification: str
    identify_dir: str
    uncertainty: str
    runs: Mapping[str, RunPaths]

    def output(self, role: str) -> str:
        """The campaign file of ``role`` (a field's name, as the stage registry names it)."""
        value = getattr(self, role)
        if not isinstance(value, str) or role == "folder":
            raise ValueError(f"a campaign has no {role} file")
        return value


def campaign_paths(campaign: Campaign, processed: str | Path) -> CampaignPaths:
    """The processed files of a campaign and of each of its runs."""
    d = f"{processed}/{campaign.root.name}"
    return CampaignPaths(
        d, summary=f"{d}/summary.json", identification=f"{d}/identify/identification.json",
        identify_dir=f"{d}/identify", uncertainty=f"{d}/uncertainty/uncertainty.json",
        runs={name: run_paths(campaign, run, processed) for name, run in campaign.runs.items()})


def settings_stamp(campaign: Campaign, run: Run, stage: str, processed: str) -> str:
    """The settings stamp of a run's stage, ``processed/<c>/<run>/.settings/<stage>.json``:
    the manifest values that stage uses, rewritten by ``reconflab rules`` only when they
    change (the make rules depend on it instead of on the manifest's mtime)."""
    return f"{processed}/{campaign.root.name}/{run.slug}/.settings/{stage}.json"


def campaign_stamp(campaign: Campaign, processed: str) -> str:
    """The campaign's settings stamp, ``processed/<c>/.settings/campaign.json``: the whole
    parsed manifest (what the campaign pages depend on)."""
    return f"{processed}/{campaign.root.name}/.settings/campaign.json"
