"""Faster TrueType subsets for the PDF figures (``pdf.fonttype`` 42).

matplotlib's PDF backend subsets the embedded fonts with fontTools once per font and
figure (:func:`matplotlib.backends._backend_pdf_ps.get_glyphs_subset`); for DejaVu Sans
that costs ~0.2-0.35 s, most of it spent parsing and subsetting the OpenType layout
tables (GSUB, GPOS, GDEF) that a PDF never uses: the backend places every glyph itself
and viewers draw glyphs by index, without shaping. :func:`lean_subsets` swaps in a
subsetter with matplotlib's options that

- also drops those layout tables (outlines, metrics, cmap and names are kept as before;
  ~0.1 s instead of ~0.3 s per font), and
- subsets to the glyphs asked for *plus* those of a fixed alphabet (printable ASCII and
  the symbols the figures use), memoised by that glyph set: the figures of a process then
  share one subset per font instead of making one each (-7 % of report-paper's CPU, for
  ~20 kB more per PDF). The bytes depend only on the glyphs asked for, not on which
  figures came before.

Used only around the PDF saves of :mod:`pipeline.report.figures`; if this
matplotlib has no such hook, the backend's own subsetter is left in place.
"""

from __future__ import annotations

import contextlib
import functools
import threading
from collections.abc import Iterable, Iterator
from typing import Any

#: Tables never used by a PDF viewer (shaping happens in matplotlib, not in the viewer).
LAYOUT_TABLES = ("GSUB", "GPOS", "GDEF", "BASE", "JSTF", "MATH")
#: fontTools subset results kept per process (font path, face, glyph set).
CACHE_SIZE = 16

_lock = threading.Lock()
#: Characters whose glyphs every subset carries (so that the figures' subsets coincide).
ALPHABET = "".join(chr(c) for c in range(0x20, 0x7F)) + "−µ×²³°–·±"


@functools.lru_cache(maxsize=32)
def _alphabet_glyphs(path: str, face_index: int) -> frozenset[int]:
    from matplotlib.ft2font import FT2Font

    font = FT2Font(path, face_index=face_index) if face_index else FT2Font(path)
    return frozenset(g for g in (font.get_char_index(ord(c)) for c in ALPHABET) if g)


class _Subset:
    """The saved subset: quacks like the fontTools TTFont that ``font_as_file`` saves."""

    def __init__(self, data: bytes) -> None:
        self._data = data

    def save(self, fh: Any, reorderTables: bool = False) -> None:
        fh.write(self._data)

    def __enter__(self) -> _Subset:
        return self

    def __exit__(self, *exc: object) -> None:
        return None


@functools.lru_cache(maxsize=CACHE_SIZE)
def _subset(path: str, face_index: int, glyphs: frozenset[int]
            ) -> tuple[bytes, tuple[tuple[int, int], ...]]:
    from fontTools import subset
    from matplotlib.backends import _backend_pdf_ps

    # matplotlib's options (get_glyphs_subset), plus the layout tables
    options = subset.Options(glyph_names=True, recommended_glyphs=True)
    options.drop_tables += [
        "FFTM", "PfEd", "BDF", "meta", "MERG", "TSIV", "Zapf", "bdat", "bloc", "cidg",
        "fdsc", "feat", "fmtx", "fond", "just", "kerx", "ltag", "morx", "trak", "xref",
        *LAYOUT_TABLES,
    ]
    options.font_number = face_index
    font = subset.load_font(path, options)
    try:
        subsetter = subset.Subsetter(options=options)
        subsetter.populate(gids=glyphs)
        subsetter.subset(font)
        data = _backend_pdf_ps.font_as_file(font).getvalue()
    finally:
        font.close()
    return data, tuple(sorted(subsetter.glyph_index_map.items()))


def _lean_get_glyphs_subset(fontfile: Any, glyphs: Iterable[int]) -> Any:
    from matplotlib.backends import _backend_pdf_ps

    path = str(fontfile)
    face = int(getattr(fontfile, "face_index", 0) or 0)
    wanted = frozenset(int(g) for g in glyphs)
    data, mapping = _subset(path, face, wanted | _alphabet_glyphs(path, face))
    return _backend_pdf_ps.SubsetResults(_Subset(data), dict(mapping))._as_cm()


@contextlib.contextmanager
def lean_subsets() -> Iterator[None]:
    """Within the block, the PDF backend uses the lean, memoised subsetter (see above)."""
    try:
        from matplotlib.backends import _backend_pdf_ps
    except ImportError:  # pragma: no cover - matplotlib without the PDF backend
        yield
        return
    original = getattr(_backend_pdf_ps, "get_glyphs_subset", None)
    if original is None or not hasattr(_backend_pdf_ps, "SubsetResults"):
        yield  # pragma: no cover - another matplotlib: its own subsetter
        return
    with _lock:
        _backend_pdf_ps.get_glyphs_subset = _lean_get_glyphs_subset
        try:
            yield
        finally:
            _backend_pdf_ps.get_glyphs_subset = original
