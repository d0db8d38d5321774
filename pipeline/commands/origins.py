"""The manifest origins of a run's settings, for :func:`pipeline.core.errors.located`."""

from __future__ import annotations

import json
import re
from collections.abc import Iterable

from pipeline.core.errors import Origin
from pipeline.core.manifest import Campaign, Run


def run_key(run: Run) -> str:
    """``runs.NAME`` as written in TOML (a name that is not a bare key quoted)."""
    bare = re.fullmatch(r"[A-Za-z0-9_-]+", run.name)
    return f"runs.{run.name if bare else json.dumps(run.name)}"


def run_origins(campaign: Campaign, run: Run, keys: Iterable[str]) -> dict[str, Origin]:
    """Parameter name -> where the manifest set it (``runs.NAME.key = value``), for the
    ``keys`` the run gives (None and empty values are not the manifest's)."""
    out = {}
    for key in keys:
        value = getattr(run, key)
        if value is None or (hasattr(value, "__len__") and not len(value)):
            continue
        if isinstance(value, tuple):
            value = list(value)
        elif hasattr(value, "items"):
            value = dict(value)
        out[key] = Origin(campaign.manifest, f"{run_key(run)}.{key}", value)
    return out
