"""The report's worker processes and PDF font subsets: same results as in one process."""

from __future__ import annotations

import io
import os
import re
import zlib

import matplotlib as mpl
import pytest
from matplotlib.figure import Figure

from pipeline.core.errors import ReportError
from pipeline.report import figures, fonts
from pipeline.report.workers import fork_map


def _pid_square(x: int) -> tuple[int, int]:
    return x * x, os.getpid()


def test_fork_map_keeps_the_order_and_uses_processes():
    out = fork_map(_pid_square, range(12), workers=3)
    assert [v for v, _ in out] == [x * x for x in range(12)]
    assert len({pid for _, pid in out} - {os.getpid()}) >= 1


def test_fork_map_with_one_worker_stays_in_this_process():
    out = fork_map(_pid_square, [1, 2], workers=1)
    assert {pid for _, pid in out} == {os.getpid()}


def test_fork_map_raises_the_first_error_in_input_order_with_its_type():
    def fail(x: int) -> int:
        if x in (2, 5):
            raise ReportError(f"f{x}.json", "broken")
        return x

    with pytest.raises(ReportError, match=r"^f2\.json: broken$") as info:
        fork_map(fail, range(8), workers=2)
    assert info.value.path == "f2.json"


def _embedded_fonts(pdf: bytes) -> list:
    from fontTools.ttLib import TTFont

    fonts_ = []
    for m in re.finditer(rb"/Length1 \d+.*?stream\r?\n", pdf, re.S):
        start = m.end()
        data = zlib.decompressobj().decompress(pdf[start:pdf.index(b"endstream", start)])
        fonts_.append(TTFont(io.BytesIO(data)))
    return fonts_


def test_lean_font_subsets_embed_the_glyphs_without_the_layout_tables():
    def pdf(lean: bool) -> bytes:
        fig = Figure(figsize=(2, 1))
        fig.text(0.1, 0.5, "t (s) −1.5×10² µs")
        if lean:
            return figures.pdf_bytes(fig)
        buf = io.BytesIO()
        with mpl.rc_context(figures._RC):                   # Type 42, matplotlib's subsets
            fig.savefig(buf, format="pdf", metadata={"CreationDate": None})
        return buf.getvalue()

    old, new = pdf(False), pdf(True)
    names = lambda b: [n[7:] for n in re.findall(rb"/BaseFont /([A-Z]{6}\+[\w-]+)", b)]  # noqa: E731
    assert names(old) == names(new) and names(new)          # the same fonts (subset tags aside)
    for key in (rb"/W \[", rb"/CIDToGIDMap", rb"/FontFile2"):
        assert len(re.findall(key, old)) == len(re.findall(key, new))
    olds, news = _embedded_fonts(old), _embedded_fonts(new)
    assert len(olds) == len(news) >= 1
    for a, b in zip(olds, news, strict=True):
        assert "GSUB" in a or "GPOS" in a                   # matplotlib keeps them ...
        assert not {"GSUB", "GPOS", "GDEF"} & set(b.keys())  # ... a PDF does not use them
        ca, cb = a.getBestCmap(), b.getBestCmap()
        assert ca and set(ca) <= set(cb)                    # every character drawn is there
        for code in ca:                                     # with the same outline
            assert a["glyf"][ca[code]].getCoordinates(a["glyf"])[0] == \
                b["glyf"][cb[code]].getCoordinates(b["glyf"])[0]
    assert figures.pdf_bytes(Figure(figsize=(1, 1))) == figures.pdf_bytes(Figure(figsize=(1, 1)))
    assert fonts._subset.cache_info().currsize >= 1


def test_fork_map_from_two_threads_at_once_gives_each_its_results():
    from concurrent.futures import ThreadPoolExecutor

    def job(offset: int) -> list[int]:
        return [v for v, _ in fork_map(_pid_square, [offset + i for i in range(6)], workers=2)]

    with ThreadPoolExecutor(2) as pool:
        a, b = pool.map(job, (0, 100))
    assert a == [i * i for i in range(6)]
    assert b == [(100 + i) ** 2 for i in range(6)]
