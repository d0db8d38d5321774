"""Pages as the CLI writes them: small (figures decimated to the screen, CSVs as files beside
the page), every CSV link a file that exists and holds the full-resolution data."""

from __future__ import annotations

import csv
import html
import io
import re
from pathlib import Path
from urllib.parse import unquote

import pytest

from pipeline.commands.pages import write_page
from pipeline.core.io import Provenance
from pipeline.core.manifest import load_campaign
from pipeline.report import figures, pagefiles
from pipeline.report.inputs import load_run
from pipeline.report.motion_page import overlay_figure

#: The most a page may weigh (bytes): a page opens at once, its data is one click away.
MAX_PAGE_BYTES = 2_000_000


def _pages(built: Path) -> list[Path]:
    return sorted(p for p in built.rglob("*.html") if "paper" not in p.parts)


def _csv_links(page: Path) -> list[tuple[str, str]]:
    """(download name, href) of every CSV link of the page."""
    text = page.read_text(encoding="utf-8")
    return [(n, html.unescape(h)) for n, h in
            re.findall(r'<a class="csv" download="([^"]+)" href="([^"]+)"', text)]


def test_no_page_exceeds_the_limit_and_none_inlines_its_csv(built, labweek):
    pages = _pages(built)
    assert len(pages) == len(load_campaign(labweek.manifest).runs) + 1   # runs, the index
    for page in pages:
        text = page.read_text(encoding="utf-8")
        assert page.stat().st_size < MAX_PAGE_BYTES, page
        assert "data:text/csv" not in text
        assert not re.search(r'(src|href)="(https?:)?//', text)    # still no network


def test_every_csv_link_is_a_file_beside_the_page(built):
    seen = 0
    for page in _pages(built):
        links = _csv_links(page)
        assert links, page
        for name, href in links:
            assert not href.startswith(("/", "data:")) and "://" not in href
            target = (page.parent / unquote(href)).resolve()
            assert target.is_file(), (page, href)
            assert target.parent == pagefiles.folder(page).resolve()
            assert target.name == name                  # saved under its download name
            assert Path(str(target) + ".provenance.json").is_file()
            rows = list(csv.reader(io.StringIO(target.read_text(encoding="utf-8"))))
            assert len(rows) >= 2, href                 # a header and at least one row
            seen += 1
        # and the folder holds nothing the page does not link (besides the sidecars)
        names = {p.name for p in pagefiles.folder(page).iterdir()}
        assert names == {n for n, _ in links} | {f"{n}.provenance.json" for n, _ in links}
    assert seen > 30


def test_the_figures_data_is_every_sample_one_click_away(built, labweek):
    """The overlay's CSV holds every measured and simulated sample of the compared window,
    while the figure itself draws only the envelope of its pixel columns."""
    page = built / "runs" / "hydrostatic_1.html"
    href = dict(_csv_links(page))["hydrostatic_1-A-overlay.csv"]
    rows = list(csv.DictReader(io.StringIO((page.parent / href).read_text(encoding="utf-8"))))
    c = load_campaign(labweek.manifest)
    data = load_run(c, c.runs["hydrostatic_1"], labweek.processed)
    comp = data.comparison.to_document()
    t_sim = data.sim["t"].to_numpy(float)
    lo, hi = figures.compared_window(comp, t_sim)
    t_meas = figures.align_measured(data.measured, ["A"], comp)["t"].to_numpy(float)
    roll = [r for r in rows if r["Channel"] == "A.roll (deg)"]
    assert sum(r["Source"] == "simulated" for r in roll) == ((t_sim >= lo) & (t_sim <= hi)).sum()
    n_measured = sum(r["Source"] == "measured" for r in roll)
    assert n_measured == ((t_meas >= lo) & (t_meas <= hi)).sum() > 7000   # 250 Hz, 30 s
    drawn = next(a for a in overlay_figure(data, "A").axes if a.get_title() == "roll (deg)")
    assert len(drawn.lines[0].get_xdata()) < n_measured / 2


def test_a_rebuilt_page_keeps_only_the_csvs_it_links(tmp_path):
    page = tmp_path / "runs" / "r1.html"
    prov = Provenance("test", (), {})
    with pagefiles.collecting(page) as files:
        a = files.add("r1-a.csv", "x\n1\n")
        b = files.add("r1-b.csv", "y\n2\n")
    assert (a, b) == ("csv/r1/r1-a.csv", "csv/r1/r1-b.csv")
    pagefiles.write(page, f'<a href="{a}"></a><a href="{b}"></a>', files, prov)
    assert (tmp_path / "runs" / "csv" / "r1" / "r1-b.csv").read_text() == "y\n2\n"
    with pagefiles.collecting(page) as files:
        files.add("r1-a.csv", "x\n3\n")
    pagefiles.write(page, "<p>", files, prov)
    left = sorted(p.name for p in (tmp_path / "runs" / "csv" / "r1").iterdir())
    assert left == ["r1-a.csv", "r1-a.csv.provenance.json"]
    assert (tmp_path / "runs" / "csv" / "r1" / "r1-a.csv").read_text() == "x\n3\n"
    with pagefiles.collecting(page) as files:
        pass
    pagefiles.write(page, "<p>", files, prov)       # no CSV left: no folder either
    assert not (tmp_path / "runs" / "csv" / "r1").exists()


def test_a_page_that_fails_to_render_writes_nothing(tmp_path):
    page = tmp_path / "index.html"

    def render() -> str:
        pagefiles.current().add("a.csv", "x\n1\n")
        raise RuntimeError("broken figure")

    with pytest.raises(RuntimeError, match="broken figure"):
        write_page(page, render, Provenance("test", (), {}))
    assert list(tmp_path.iterdir()) == []
    assert pagefiles.current() is None


def test_two_different_csvs_under_one_name_are_refused():
    files = pagefiles.PageFiles("p")
    assert files.add("t.csv", "a\n") == files.add("t.csv", "a\n")
    with pytest.raises(ValueError, match=r"two different CSVs of page 'p' are named 't\.csv'"):
        files.add("t.csv", "b\n")
    with pytest.raises(ValueError, match="plain file name"):
        files.add("../t.csv", "a\n")
