"""Where the uncertainty stage writes below ``processed/<campaign>/uncertainty/``."""

from __future__ import annotations

from pathlib import Path

from pipeline.core.layout import campaign_paths
from pipeline.core.manifest import Campaign, Run


def uncertainty_dir(campaign: Campaign, processed: str | Path) -> Path:
    """``processed/<c>/uncertainty``: uncertainty.json, bands/, chunks/."""
    return Path(processed) / campaign.root.name / "uncertainty"


def document_path(campaign: Campaign, processed: str | Path) -> Path:
    """The campaign's uncertainty document (the make target)."""
    return Path(campaign_paths(campaign, processed).uncertainty)


def bands_path(campaign: Campaign, run: Run, processed: str | Path) -> Path:
    """A run's prediction bands, ``bands/<run>.parquet``."""
    return uncertainty_dir(campaign, processed) / "bands" / f"{run.slug}.parquet"


def identification_path(campaign: Campaign, processed: str | Path) -> Path:
    """The identification stage's document (read, never written, here)."""
    return Path(campaign_paths(campaign, processed).identification)
