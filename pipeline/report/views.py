"""What every page shares: the views the templates read, the jinja2 environment
(autoescape on for everything) and the embedded figures.

Manifest text (run names, notes, topics, descriptions) only ever reaches the templates as
values, so the environment escapes it; the one piece of trusted markup is the templates
themselves. Figures are embedded as ``data:`` SVG images (decimated to what the screen
resolves, :mod:`pipeline.report.decimate`); the CSV of every table and figure is a file
beside the page (:mod:`pipeline.report.pagefiles`), so a page and its ``csv/`` folder open
from file:// with no network.
"""

from __future__ import annotations

import functools
import json
import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from urllib.parse import quote

import jinja2

from pipeline.report import figures, pagefiles, svgpack
from pipeline.report.tables import Table

PX_PER_IN = 96  #: CSS px per inch: a figure w in wide shows w * 96 px wide


@dataclass(frozen=True)
class FigureView:
    """An embedded figure: ``data:`` URI, alt text, caption and its size in CSS px; ``data``
    (optional) is what it draws, offered beside it as a CSV download named ``data_name``."""

    id: str
    uri: str
    alt: str
    caption: str
    width_px: int
    height_px: int
    css: str = ""
    data: Table | None = None
    data_name: str = ""


@dataclass(frozen=True)
class Section:
    """A titled part of a run page."""

    id: str
    title: str
    tables: tuple[Table, ...] = ()
    figures: tuple[FigureView, ...] = ()
    text: str = ""
    items: tuple[str, ...] = ()
    css: str = ""


@dataclass(frozen=True)
class InputView:
    path: str
    sha256: str
    made_by: str


@dataclass(frozen=True)
class ProvenanceView:
    """The provenance block: what the page was built from, when, how and by what."""

    stage: str
    version: str
    git_revision: str | None
    created_utc: str
    command: str
    parameters: tuple[tuple[str, str], ...]
    inputs: tuple[InputView, ...]


@dataclass(frozen=True)
class Link:
    name: str
    href: str
    kind: str = ""


@dataclass(frozen=True)
class RunNav:
    """Links of a run page: the campaign index and the neighbouring runs."""

    index_href: str = "../index.html"
    prev: Link | None = None
    next: Link | None = None


def provenance_view(record: Mapping[str, Any], command: str,
                    upstream: Mapping[str, Mapping[str, Any] | None] | None = None,
                    base: Path | None = None) -> ProvenanceView:
    """The provenance block from a :meth:`pipeline.core.io.Provenance.record`.

    Args:
        record: the page's provenance record (the same one its sidecar holds).
        command: how the page was built (the command line).
        upstream: input path -> that file's own provenance sidecar (stage that made it).
        base: show input paths relative to this folder when below it.
    """
    upstream = upstream or {}
    inputs = []
    for item in record.get("inputs", []):
        path = str(item.get("path", ""))
        up = upstream.get(path)
        made_by = "–"
        if up:
            made_by = (f"{up.get('stage', '?')} (reconflab {up.get('version', '?')}, "
                       f"{up.get('created_utc', '?')})")
        inputs.append(InputView(show_path(path, base), str(item.get("sha256", "")), made_by))
    params = tuple((str(k), json.dumps(v, sort_keys=True) if not isinstance(v, str) else v)
                   for k, v in sorted(record.get("parameters", {}).items()) if k != "command")
    return ProvenanceView(
        stage=str(record.get("stage", "")), version=str(record.get("version", "")),
        git_revision=record.get("git_revision"), created_utc=str(record.get("created_utc", "")),
        command=command, parameters=params, inputs=tuple(inputs),
    )


def show_path(path: str | Path, base: Path | None) -> str:
    p = Path(path)
    if base is not None:
        try:
            return str(p.resolve().relative_to(base.resolve()))
        except ValueError:
            pass
    return str(p)


def csv_uri(table: Table) -> str:
    """A ``data:text/csv`` URI holding the table as CSV (for a download link)."""
    return "data:text/csv;charset=utf-8," + quote(table.to_csv(), safe="")


def csv_href(table: Table, name: str) -> str:
    """The download link of ``table`` as the file ``name``: a relative link to that file
    beside the page while it renders inside :func:`pipeline.report.pagefiles.collecting`,
    else (a page rendered alone) a :func:`csv_uri`."""
    files = pagefiles.current()
    return csv_uri(table) if files is None else files.add(name, table.to_csv())


@functools.cache


def environment() -> jinja2.Environment:
    """The template environment: autoescape on for every template and string."""
    env = jinja2.Environment(
        loader=jinja2.PackageLoader("pipeline.report", "templates"),
        autoescape=True,
        undefined=jinja2.StrictUndefined,
        trim_blocks=False,
        lstrip_blocks=False,
        keep_trailing_newline=True,
    )
    env.filters["csv_href"] = csv_href
    return env


def table_html(table: Table, csv_name: str, links: Mapping[int, str] | None = None,
               link_key: str = "run") -> str:
    """One table as the page shows it (used by the golden-file tests)."""
    # a template's macros are set on its module at run time: the stubs cannot name them
    macro = environment().get_template("macros.html").module.data_table  # type: ignore[attr-defined]
    return str(macro(table, csv_name, links=links, link_key=link_key))


def figure_view(fig: Any, fig_id: str, alt: str, caption: str, css: str = "",
                data: Table | None = None, data_name: str = "") -> FigureView:
    """Render a matplotlib figure to an embedded SVG view (ids salted by ``fig_id``), packed
    for the screen (:func:`pipeline.report.svgpack.pack`)."""
    svg = svgpack.pack(figures.svg_bytes(fig, fig_id))
    w, h = fig.get_size_inches()
    return FigureView(fig_id, figures.svg_data_uri(svg), alt, caption,
                      round(w * PX_PER_IN), round(h * PX_PER_IN), css, data, data_name)


def call(job: Callable[[], Any]) -> Any:
    """Run ``job`` (what a worker of :func:`pipeline.report.workers.fork_map` is given)."""
    return job()


def relative_href(target: Path, page: Path) -> str:
    """A relative link from ``page`` to ``target`` (both file paths)."""
    return Path(os.path.relpath(target, page.parent)).as_posix()

