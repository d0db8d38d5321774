"""The data-quality document of a run (``quality.json``; docs/formats.md, "Data quality").

One entry per tracked body (:class:`~pipeline.quality.measures.BodyQuality` as JSON: numbers
in s, Hz, ms, mm, m and deg as the field names say), plus the run's name and the rates of the
ingested and filtered tables. Written and read here only.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from typing import Any

import pandas as pd

from pipeline.core.errors import PipelineError
from pipeline.core.schemas import schema_version
from pipeline.quality.measures import BodyQuality, body_quality

SCHEMA_VERSION = schema_version("quality")


def _plain(value: Any) -> Any:
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: _plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def run_quality(raw: pd.DataFrame, filtered: pd.DataFrame, bodies: Sequence[str],
                run: str) -> dict[str, Any]:
    """The quality document of a run's bodies (without provenance)."""
    meta_raw = raw.attrs.get("metadata", {}) or {}
    meta_f = filtered.attrs.get("metadata", {}) or {}
    counts = meta_raw.get("bodies", {}) or {}
    groups = (meta_f.get("filter", {}) or {}).get("groups", {}) or {}
    out: list[BodyQuality] = []
    for b in bodies:
        if f"{b}.x" not in raw or f"{b}.x" not in filtered:
            raise PipelineError(None, f"body {b!r} is not in the pose table; bodies present: "
                                      f"{', '.join(sorted(counts)) or 'none'}")
        out.append(body_quality(raw, filtered, b, counts.get(b), groups.get(b)))
    filt = meta_f.get("filter", {}) or {}
    return {"schema_version": SCHEMA_VERSION, "run": run,
            "filter_fs_hz": filt.get("fs_hz"), "cutoff_hz":
            (filt.get("parameters", {}) or {}).get("cutoff_hz"),
            "bodies": {q.body: _plain(q) for q in out}}


def check_quality(doc: Mapping[str, Any]) -> None:
    """A quality document must carry its schema version and bodies."""
    if doc.get("schema_version") != SCHEMA_VERSION or not isinstance(doc.get("bodies"),
                                                                     Mapping):
        raise PipelineError(None, "not a data-quality document of this version; rebuild it "
                                  "with `reconflab quality-run`")
