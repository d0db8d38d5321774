"""What every page command shares: the provenance recorded once for a page and its sidecar,
the command line it states, the page and its CSVs written together (nothing when rendering
fails), and the page that says a campaign-wide stage failed."""

from __future__ import annotations

import argparse
import functools
import shlex
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pipeline.core.errors import ReportError


@functools.cache
def recorded_class() -> type:
    """RecordedProvenance, defined on first use: pipeline.core.io imports pandas, and every CLI
    call imports this module to build the parser."""
    from pipeline.core.io import Provenance

    @dataclass(frozen=True)
    class RecordedProvenance(Provenance):
        """A provenance record taken once, so that a page and its sidecar show the same one."""

        recorded: Mapping[str, Any] = field(default_factory=dict)

        def record(self) -> dict[str, Any]:
            return dict(self.recorded)

    return RecordedProvenance


def command_line(args: argparse.Namespace, *positional: str) -> str:
    parts = ["reconflab", args.command, str(args.manifest), *positional,
             "--processed", str(args.processed), "--out", str(args.out)]
    return shlex.join(parts)


def check_out(out: Path, suffix: str) -> None:
    if out.suffix != suffix:
        raise ReportError(out, f"the output must be a {suffix} file")


def page_provenance(stage: str, inputs: list[Path], params: dict[str, Any]) -> Any:
    """A RecordedProvenance (a pipeline.core.io.Provenance whose record is taken now)."""
    from pipeline.core.io import Provenance, existing

    base = Provenance(stage, existing(inputs), params)
    return recorded_class()(base.stage, base.inputs, base.parameters, base.record())


def write_page(out: Path, render: Any, provenance: Any) -> None:
    """Render a page (``render()`` returns its HTML) collecting its CSVs, then write them
    beside it and the page (:mod:`pipeline.report.pagefiles`): nothing is written when
    rendering fails."""
    from pipeline.report import pagefiles

    with pagefiles.collecting(out) as files:
        html = render()
    pagefiles.write(out, html, files, provenance)


def page_view(prov: Any, command: str) -> Any:
    from pipeline.report.inputs import upstream
    from pipeline.report.views import provenance_view

    ups = {p: upstream(Path(p)) for p in prov.inputs}
    return provenance_view(prov.recorded, command, ups, Path.cwd())


def hashed_once(stage: str, inputs: tuple[str, ...], params: dict[str, Any],
                 hashed: dict[str, str]) -> Any:
    """Provenance(stage, inputs, params), its inputs' SHA-256 taken from ``hashed`` (and
    added to it): the paper's exports name the same few processed files many times."""
    from pipeline.core.io import Provenance, sha256_file

    record = Provenance(stage, (), params).record()
    record["inputs"] = [{"path": p, "sha256": hashed.get(p) or hashed.setdefault(
        p, sha256_file(p))} for p in map(str, inputs)]
    return recorded_class()(stage, tuple(inputs), params, record)


def failed_stage_page(args: argparse.Namespace, campaign: Any, document: Path,
                      title: str) -> bool:
    """When a campaign-wide stage's document is missing because its last attempt failed,
    write the page that says so (a whole page, with provenance) and return True."""
    from pipeline.core.status import read_status, status_path
    from pipeline.report.views import environment

    st = read_status(document)
    if document.exists() or st is None or st.ok:
        return False
    command = command_line(args)
    prov = page_provenance(f"report-{st.stage}", [campaign.manifest, status_path(document)],
                           {"processed": str(args.processed), "command": command})
    view = page_view(prov, command)
    # through write_page: the CSVs of the page it replaces go with it
    write_page(args.out, lambda: environment().get_template("failed.html").render(
        campaign=campaign, title=title, status=st, prov=view, stem=campaign.root.name), prov)
    return True
