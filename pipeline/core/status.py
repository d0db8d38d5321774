"""Status records: the outcome of the last attempt at each output of a run.

Every command of a recorded stage (:data:`pipeline.core.stages.RECORDED`: ``ingest-run``,
``filter-run``, ``quality-run``, ``thrust-run``, ``simulate-run``, ``compare-run`` and the
campaign's ``identify`` and ``uncertainty``) leaves, beside the output it was asked for, a
record of how its last attempt ended: ``<dir>/.status/<output name>.json``, written
atomically. A failed attempt writes no output and removes the stale one (with its
provenance sidecar), so that what exists under processed/ always matches its inputs and
make retries the stage next time. An
attempt whose input was not built because an earlier stage of the run failed is recorded as
``skipped``, naming that input, so that the campaign page shows the stage that really failed.

The campaign pages read the records (:func:`run_failure`, :func:`campaign_failures`) to list
the runs and campaign-wide stages that failed, with the stage and the one-line error;
``reconflab status`` reads the same and exits non-zero while any failed.
A record is a whole output of its own: it is never partial.
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from pipeline.core.schemas import schema_version
from pipeline.core.stages import CAMPAIGN_RECORDED

if TYPE_CHECKING:
    from pipeline.core.layout import CampaignPaths

STATUS_DIR = ".status"
SCHEMA_VERSION = schema_version("status")


@dataclass(frozen=True)
class StageStatus:
    """How the last attempt at one output ended.

    Attributes:
        stage: the command's stage (a recorded stage's name in
            :mod:`pipeline.core.stages`: ``ingest``, ``filter``, ..., ``uncertainty``).
        output: the output the attempt was to write (as the command was given it).
        outcome: ``ok``, ``failed`` or ``skipped`` (an input was not built).
        error: the one-line error (``<file>: <message>``) of a failed or skipped attempt.
        cause: for ``skipped``, the missing input whose own attempt failed.
    """

    stage: str
    output: str
    outcome: str
    error: str = ""
    cause: str = ""

    @property
    def ok(self) -> bool:
        return self.outcome == "ok"


def status_path(output: str | Path) -> Path:
    """Where the status record of ``output`` lives: ``<dir>/.status/<name>.json``."""
    out = Path(output)
    return out.parent / STATUS_DIR / f"{out.name}.json"


def write_status(status: StageStatus) -> None:
    """Write the record of ``status.output`` atomically."""
    from pipeline.core.io import atomic_open

    doc = {"schema_version": SCHEMA_VERSION, **asdict(status)}
    with atomic_open(status_path(status.output)) as fh:
        fh.write(json.dumps(doc, indent=1, ensure_ascii=False) + "\n")


def read_status(output: str | Path) -> StageStatus | None:
    """The record of ``output``'s last attempt, or None when there is none (or it cannot
    be read: a record is written atomically, so that means it was never written)."""
    try:
        doc: dict[str, Any] = json.loads(status_path(output).read_text(encoding="utf-8"))
        return StageStatus(stage=str(doc["stage"]), output=str(doc["output"]),
                           outcome=str(doc["outcome"]), error=str(doc.get("error", "")),
                           cause=str(doc.get("cause", "")))
    except (OSError, ValueError, KeyError, TypeError):
        return None


def failed_input(inputs: Iterable[str | Path]) -> tuple[Path, StageStatus] | None:
    """The first input that does not exist because its own last attempt did not succeed."""
    for f in inputs:
        p = Path(f)
        if p.exists():
            continue
        st = read_status(p)
        if st is not None and not st.ok:
            return p, st
    return None


def run_failure(outputs: Iterable[str]) -> StageStatus | None:
    """The failure of a run: the first of its outputs (in flow order) whose last attempt
    failed; a skipped one only when no output failed (its cause is then outside the run,
    e.g. the thrust fit it uses). None when no attempt of the run failed."""
    skipped = None
    for out in outputs:
        st = read_status(out)
        if st is None or st.ok:
            continue
        if st.outcome == "failed":
            return st
        skipped = skipped or st
    return skipped


def campaign_failures(paths: CampaignPaths) -> dict[str, StageStatus]:
    """The campaign-wide stages whose last attempt failed (identify, uncertainty: the
    recorded stages that run once per campaign), stage name -> its record, in flow order."""
    out = {}
    for stage in CAMPAIGN_RECORDED:
        for role in stage.campaign_writes:
            st = read_status(paths.output(role))
            if st is not None and not st.ok:
                out[stage.name] = st
    return out
