"""The schema version of every JSON document the pipeline writes, one integer per kind.

A kind's version is raised when its fields change (docs/formats.md, "Schema versions",
lists what each version holds); the writers take their number from here
(:func:`pipeline.core.io.write_json` adds it to the document) and the readers check it
with :func:`check_schema_version`.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from types import MappingProxyType
from typing import Any

from pipeline.core.errors import PipelineError

SCHEMA_VERSIONS: Mapping[str, int] = MappingProxyType({
    "thrust_fit": 1,  # processed/<c>/<run>/thrust_fit.json
    "run_simulation": 1,  # the record in sim.parquet's metadata and sidecar
    "comparison": 1,  # processed/<c>/<run>/comparison.json (and identify/<run>/)
    "quality": 1,  # processed/<c>/<run>/quality.json
    "summary": 1,  # processed/<c>/summary.json
    "identification": 2,  # processed/<c>/identify/identification.json
    "uncertainty": 1,  # processed/<c>/uncertainty/uncertainty.json
    "paper_manifest": 1,  # reports/<c>/paper/MANIFEST.json
    "provenance": 1,  # every <file>.provenance.json and the record inside outputs
    "status": 1,  # processed/<c>/<run>/.status/<output>.json
    "settings": 1,  # processed/<c>/.settings/ and <run>/.settings/ stamps
    "benchmark": 1,  # the results of benchmarks/
})
"""Each document kind's current schema version."""


def schema_version(kind: str) -> int:
    """The current schema version of documents of ``kind`` (a key of SCHEMA_VERSIONS)."""
    try:
        return SCHEMA_VERSIONS[kind]
    except KeyError:
        raise ValueError(f"no schema version for document kind {kind!r}; add it to "
                         f"pipeline.core.schemas.SCHEMA_VERSIONS") from None


def check_schema_version(doc: Mapping[str, Any], kind: str, path: str | Path | None) -> None:
    """A PipelineError naming ``path`` unless ``doc`` is of ``kind``'s current version.

    A document without the field was written before the versions were recorded and holds
    version 1's fields, so it is read as version 1."""
    found = doc.get("schema_version", 1)
    expected = schema_version(kind)
    if found != expected:
        raise PipelineError(path, f"a {kind.replace('_', ' ')} document of schema_version "
                                  f"{found!r}; this reconflab reads version {expected} "
                                  f"(rebuild it with this version)")
