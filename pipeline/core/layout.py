"""The processed layout: where each stage writes a run's outputs below ``processed/``, and
where ``reconflab rules`` keeps the settings stamps the make rules depend on."""

from __future__ import annotations

from pipeline.core.manifest import Campaign, Run


def run_outputs(campaign: Campaign, run: Run, processed: str) -> dict[str, str]:
    """The processed files of a run, by role (``mocap``, ``sim``, ``fit``, ...)."""
    d = f"{processed}/{campaign.root.name}/{run.slug}"
    if run.kind == "thrust":
        return {
            "loadcell": f"{d}/loadcell.parquet",
            "loadcell_filtered": f"{d}/loadcell_filtered.parquet",
            "fit": f"{d}/thrust_fit.json",
        }
    out = {"mocap": f"{d}/mocap.parquet", "mocap_filtered": f"{d}/mocap_filtered.parquet",
           "quality": f"{d}/quality.json"}
    if run.kind == "measurement":
        return out
    if run.kind == "hydrodynamic" and run.pwm_topic:
        out["pwm"] = f"{d}/pwm.parquet"
    out["sim"] = f"{d}/sim.parquet"
    out["comparison"] = f"{d}/comparison.json"
    return out


def settings_stamp(campaign: Campaign, run: Run, stage: str, processed: str) -> str:
    """The settings stamp of a run's stage, ``processed/<c>/<run>/.settings/<stage>.json``:
    the manifest values that stage uses, rewritten by ``reconflab rules`` only when they
    change (the make rules depend on it instead of on the manifest's mtime)."""
    return f"{processed}/{campaign.root.name}/{run.slug}/.settings/{stage}.json"


def campaign_stamp(campaign: Campaign, processed: str) -> str:
    """The campaign's settings stamp, ``processed/<c>/.settings/campaign.json``: the whole
    parsed manifest (what the campaign pages depend on)."""
    return f"{processed}/{campaign.root.name}/.settings/campaign.json"
