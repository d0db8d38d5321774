"""The CSV downloads of a page, written as files beside it: ``<folder>/csv/<stem>/<name>``
for the page ``<folder>/<stem>.html``, each linked from the page by a relative href.

Every table and every figure of a page offers its numbers as CSV, figures at full
resolution (every sample). Inlined as ``data:`` links they made a demo page megabytes large;
as files they cost the page one short link each. The page still needs no network: it opens
from the file system with its ``csv/`` folder beside it.

A page is rendered in memory inside :func:`collecting` (the templates' ``csv_href`` filter
adds each CSV to the collection and returns its link); :func:`write` then writes the CSVs,
removes those a previous build left that the page no longer links, and writes the page
last. Rendered outside :func:`collecting` (library use), a page inlines its CSVs as
``data:`` links and stays one file.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from contextvars import ContextVar
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from urllib.parse import quote

from pipeline.core.errors import ReportError
from pipeline.core.io import SIDECAR_SUFFIX, write_text

#: The folder (below the page's own) that holds the CSVs of the pages beside it.
FOLDER = "csv"


def folder(page: str | Path) -> Path:
    """Where the CSVs of ``page`` go: ``<its folder>/csv/<its stem>/``."""
    p = Path(page)
    return p.parent / FOLDER / p.stem


@dataclass
class PageFiles:
    """The CSVs one page links to, by file name (filled while the page renders)."""

    stem: str
    files: dict[str, str] = field(default_factory=dict)

    def add(self, name: str, text: str) -> str:
        """Keep ``text`` as the file ``name`` and return the page's relative link to it; a
        name given twice must hold the same text (two tables never share a file)."""
        if not name or "/" in name or name.startswith("."):
            raise ValueError(f"a CSV beside a page needs a plain file name, not {name!r}")
        if self.files.setdefault(name, text) != text:
            raise ValueError(f"two different CSVs of page {self.stem!r} are named {name!r}")
        return "/".join(quote(part) for part in (FOLDER, self.stem, name))


_CURRENT: ContextVar[PageFiles | None] = ContextVar("page_files", default=None)


def current() -> PageFiles | None:
    """The collection of the page being rendered, None outside :func:`collecting`."""
    return _CURRENT.get()


@contextlib.contextmanager
def collecting(page: str | Path) -> Iterator[PageFiles]:
    """Collect the CSVs of ``page`` (its path decides their folder) while it renders."""
    files = PageFiles(Path(page).stem)
    token = _CURRENT.set(files)
    try:
        yield files
    finally:
        _CURRENT.reset(token)


def write(page: str | Path, html: str, files: PageFiles, provenance: Any) -> None:
    """Write the CSVs of ``page`` (each with ``provenance``, the page's, in a sidecar), remove
    the files of its folder it no longer links, then write the page itself."""
    page = Path(page)
    if files.stem != page.stem:
        raise ReportError(page, f"the CSVs were collected for the page {files.stem!r}")
    target = folder(page)
    for name, text in files.files.items():
        write_text(target / name, text, provenance)
    keep = {*files.files, *(n + SIDECAR_SUFFIX for n in files.files)}
    if target.is_dir():
        for old in target.iterdir():
            # dot files are other writers' temporaries (pipeline.core.io.atomic_open)
            if old.is_file() and old.name not in keep and not old.name.startswith("."):
                old.unlink()
        with contextlib.suppress(OSError):  # only when nothing is left in it
            target.rmdir()
    write_text(page, html, provenance)
